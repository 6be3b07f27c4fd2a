"""The training config: one typed dataclass; CLI flags map onto its fields, unknown keys fail."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, field
from typing import Any, get_type_hints

import torch

from inteliplan.runtime.errors import ConfigError
from inteliplan.runtime.llm.lora import DEFAULT_TARGETS

BASE_DTYPES = ("auto", "fp32", "bf16")


def fast_bf16() -> bool:
    """Does this machine run bf16 matmuls natively?"""
    if torch.cuda.is_available():
        return torch.cuda.is_bf16_supported()
    return torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()


def resolve_dtype(name: str) -> torch.dtype:
    if name == "auto":
        name = "bf16" if fast_bf16() else "fp32"
    return {"fp32": torch.float32, "bf16": torch.bfloat16}[name]


@dataclass
class TrainConfig:
    data: list[str] = field(default_factory=list)  # dataset folders (with train.jsonl) or JSONL files
    out: str = "out/adapter"
    base: str | None = None  # None: the embedded SmolLM2 GGUF
    # An adapter folder to start from (warm start on a changed dataset) instead of LoRA's zero
    # init: it must have been trained on this base with the same rank, targets and layers.
    init: str | None = None
    rank: int = 16
    alpha: float = 32.0
    dropout: float = 0.0
    targets: list[str] = field(default_factory=lambda: list(DEFAULT_TARGETS))
    # LoRA in the top N layers only (None: all). The frozen bottom's output is computed once per
    # sample and reused every epoch, which makes a step about N/n_layers as costly. The defaults
    # are the shipped adapter's recipe, sized for quality first (see the README's training
    # section for the time on 2 cores and what smaller recipes cost in loss).
    lora_layers: int | None = 12
    lr: float = 5e-4
    weight_decay: float = 0.0
    warmup_steps: int = 10
    min_lr_ratio: float = 0.1
    epochs: int = 3
    batch_size: int = 4
    grad_accum: int = 1
    max_grad_norm: float = 1.0
    max_len: int = 512
    # The frozen base's dtype: "auto" takes bf16 where the CPU computes it natively (AMX or
    # AVX512-BF16: 1.4x faster than fp32 there) and fp32 elsewhere (bf16 is 2.5x slower than fp32
    # on an AVX-512 Skylake, measured). LoRA weights and AdamW stay fp32.
    base_dtype: str = "auto"
    # Compute each micro-batch's shared system prompt once (same loss as padding; data.share).
    packing: bool = True
    seed: int = 0
    eval_fraction: float = 0.05
    eval_every: int = 50
    save_every: int = 50
    resume: bool = False
    max_steps: int | None = None  # cap on optimizer steps (for quick runs)
    stop_after: int | None = None  # stop (checkpointed) after this many steps, as an interruption would
    threads: int | None = None

    def __post_init__(self):
        if not self.data:
            raise ConfigError("data: give at least one dataset folder or train.jsonl")
        checks = [
            (self.rank >= 1, "rank must be >= 1"), (self.alpha > 0, "alpha must be > 0"),
            (0 <= self.dropout < 1, "dropout must be in [0, 1)"), (self.lr > 0, "lr must be > 0"),
            (self.epochs >= 1, "epochs must be >= 1"), (self.batch_size >= 1, "batch_size must be >= 1"),
            (self.grad_accum >= 1, "grad_accum must be >= 1"), (self.max_len >= 16, "max_len must be >= 16"),
            (0 <= self.eval_fraction < 0.5, "eval_fraction must be in [0, 0.5)"),
            (self.eval_every >= 1 and self.save_every >= 1, "eval_every and save_every must be >= 1"),
            (0 <= self.min_lr_ratio <= 1, "min_lr_ratio must be in [0, 1]"),
            (bool(self.targets), "targets must name at least one module"),
            (self.lora_layers is None or self.lora_layers >= 1, "lora_layers must be >= 1"),
            (self.base_dtype in BASE_DTYPES, f"base_dtype must be one of {', '.join(BASE_DTYPES)}"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"unknown train config key {unknown[0]!r}; known: {', '.join(sorted(known))}")
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# Fields that are run controls, not part of what defines the trained adapter.
RUN_CONTROLS = ("resume", "stop_after", "threads", "out")


def defining(cfg: TrainConfig) -> dict:
    """The settings that define a run's result (not how it is run): a checkpoint resumes only
    under the same ones, and the adapter's manifest records them."""
    return {k: v for k, v in cfg.to_dict().items() if k not in RUN_CONTROLS}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """One flag per config field: `--batch-size 8`, `--base-dtype bf16`, `--data A B`."""
    hints = get_type_hints(TrainConfig)
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        hint = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if hint is bool:
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=default)
        elif f.name in ("data", "targets"):
            p.add_argument(flag, nargs="+", default=default)
        else:
            base = {int: int, float: float}.get(hint)
            if base is None:
                base = int if "int" in str(hint) else str
            p.add_argument(flag, type=base, default=default)


def from_args(args: argparse.Namespace) -> TrainConfig:
    return TrainConfig.from_dict({f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)})
