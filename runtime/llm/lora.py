"""LoRA: one `LoRALinear` module plus a few free functions.

It lives in the runtime because the robot loads adapters; the trainer imports it from here.
Keys follow peft's saved naming (`base_model.model.<module>.lora_A.weight`), so a saved adapter
loads with `peft.PeftModel.from_pretrained` onto the Hugging Face base as well.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn

DEFAULT_TARGETS = ("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj")
PEFT_PREFIX = "base_model.model."


class LoRALinear(nn.Module):
    """y = base(x) + (alpha / r) * B(A(dropout(x))), with A kaiming-initialised and B zero."""

    def __init__(self, base: nn.Linear, r: int, alpha: float, dropout: float = 0.0):
        super().__init__()
        if r < 1:
            raise ValueError("LoRA rank must be >= 1")
        self.base, self.r, self.alpha, self.scaling = base, r, alpha, alpha / r
        dev = base.weight.device if base.weight.device.type != "meta" else None
        self.lora_A = nn.Linear(base.in_features, r, bias=False, device=dev, dtype=torch.float32)
        self.lora_B = nn.Linear(r, base.out_features, bias=False, device=dev, dtype=torch.float32)
        nn.init.kaiming_uniform_(self.lora_A.weight, a=math.sqrt(5))
        nn.init.zeros_(self.lora_B.weight)
        self.dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()
        self.merged = False
        self.enabled = True

    def delta(self) -> torch.Tensor:
        return (self.lora_B.weight @ self.lora_A.weight) * self.scaling

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.base(x)
        if self.merged or not self.enabled:
            return y
        # The adapter runs in fp32 even over a bf16 base, so that small updates are not lost.
        z = self.lora_B(self.lora_A(self.dropout(x).to(self.lora_A.weight.dtype)))
        return torch.add(y, z.to(y.dtype), alpha=self.scaling)  # one fused op, not mul then add

    @torch.no_grad()
    def merge(self) -> None:
        if not self.merged:
            self.base.weight += self.delta().to(self.base.weight.dtype)
            self.merged = True

    @torch.no_grad()
    def unmerge(self) -> None:
        if self.merged:
            self.base.weight -= self.delta().to(self.base.weight.dtype)
            self.merged = False


def inject_lora(model: nn.Module, r: int, alpha: float, dropout: float = 0.0,
                targets: tuple[str, ...] = DEFAULT_TARGETS,
                layers: tuple[int, ...] | None = None) -> list[str]:
    """Wrap every nn.Linear whose last name component matches a target pattern (within
    `model.layers.N` for N in `layers`, when given); returns the wrapped names."""
    wrapped = []
    for name, module in list(model.named_modules()):
        if layers is not None and _layer_index(name) not in layers:
            continue
        for child_name, child in list(module.named_children()):
            if isinstance(child, nn.Linear) and any(fnmatch.fnmatch(child_name, t) for t in targets):
                setattr(module, child_name, LoRALinear(child, r, alpha, dropout))
                wrapped.append(f"{name}.{child_name}" if name else child_name)
    if not wrapped:
        raise ValueError(f"no nn.Linear matched the LoRA targets {targets}")
    return wrapped


def _layer_index(name: str) -> int | None:
    parts = name.split(".")
    for i, part in enumerate(parts[:-1]):
        if part == "layers" and parts[i + 1].isdigit():
            return int(parts[i + 1])
    return None


def lora_modules(model: nn.Module) -> Iterator[tuple[str, LoRALinear]]:
    for name, module in model.named_modules():
        if isinstance(module, LoRALinear):
            yield name, module


def mark_only_lora_trainable(model: nn.Module) -> list[nn.Parameter]:
    for p in model.parameters():
        p.requires_grad_(False)
    params = []
    for _, m in lora_modules(model):
        for p in (m.lora_A.weight, m.lora_B.weight):
            p.requires_grad_(True)
            params.append(p)
    return params


def lora_state_dict(model: nn.Module) -> dict[str, torch.Tensor]:
    """Adapter-only weights, in peft's saved key naming."""
    out = {}
    for name, m in lora_modules(model):
        out[f"{PEFT_PREFIX}{name}.lora_A.weight"] = m.lora_A.weight.detach().clone()
        out[f"{PEFT_PREFIX}{name}.lora_B.weight"] = m.lora_B.weight.detach().clone()
    return out


def load_lora_state_dict(model: nn.Module, state: dict[str, torch.Tensor]) -> None:
    expected = lora_state_dict(model)
    missing = sorted(set(expected) - set(state))
    if missing:
        raise KeyError(f"adapter lacks {missing[0]}")
    with torch.no_grad():
        for name, m in lora_modules(model):
            m.lora_A.weight.copy_(state[f"{PEFT_PREFIX}{name}.lora_A.weight"])
            m.lora_B.weight.copy_(state[f"{PEFT_PREFIX}{name}.lora_B.weight"])


def merge_state_dict(base: dict[str, torch.Tensor], adapter: dict[str, torch.Tensor],
                     scaling: float) -> dict[str, torch.Tensor]:
    """A pure function: base weights + scaling * B @ A for every adapted module; base untouched."""
    merged = dict(base)
    for key, a in adapter.items():
        if not key.endswith(".lora_A.weight"):
            continue
        module = key[len(PEFT_PREFIX):-len(".lora_A.weight")]
        w_key = f"{module}.weight"
        if w_key not in base:
            raise KeyError(f"adapter module {module} has no base weight {w_key}")
        b = adapter[key.replace(".lora_A.", ".lora_B.")]
        w = base[w_key]
        merged[w_key] = (w.float() + scaling * (b.float() @ a.float())).to(w.dtype)
    return merged


@contextmanager
def disable_adapter(model: nn.Module):
    """Run the base model alone inside the block (merged modules are unmerged meanwhile)."""
    state = [(m, m.merged, m.enabled) for _, m in lora_modules(model)]
    for m, merged, _ in state:
        if merged:
            m.unmerge()
        m.enabled = False
    try:
        yield model
    finally:
        for m, merged, enabled in state:
            m.enabled = enabled
            if merged:
                m.merge()
