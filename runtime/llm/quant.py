"""Optional int8 weight-only linear layers for faster CPU decoding.

Decoding one token reads every weight once, so on a memory-bound CPU the speed follows the bytes
read: int8 weights with a per-row scale read a quarter of fp32. Activations stay fp32. It changes
the numbers slightly (per-row symmetric rounding), so it is an option, compared in bench/llm.py,
never the default.
"""

from __future__ import annotations

import torch
from torch import nn


class Int8Linear(nn.Module):
    def __init__(self, linear: nn.Linear):
        super().__init__()
        w = linear.weight.detach().float()
        scale = w.abs().amax(dim=1).clamp(min=1e-12) / 127.0
        self.register_buffer("qweight", torch.round(w / scale[:, None]).to(torch.int8))
        self.register_buffer("scale", scale)
        self.bias = linear.bias
        self.in_features, self.out_features = linear.in_features, linear.out_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        flat = x.reshape(-1, self.in_features).float()
        y = torch._weight_int8pack_mm(flat, self.qweight, self.scale)
        if self.bias is not None:
            y = y + self.bias
        return y.reshape(*x.shape[:-1], self.out_features).to(x.dtype)


def quantize_int8(model: nn.Module, skip: tuple[str, ...] = ("lm_head",)) -> int:
    """Replace the decoder's nn.Linear layers in place; returns how many were replaced."""
    n = 0
    for name, module in list(model.named_modules()):
        for child_name, child in list(module.named_children()):
            full = f"{name}.{child_name}" if name else child_name
            if isinstance(child, nn.Linear) and not any(full.startswith(s) for s in skip):
                setattr(module, child_name, Int8Linear(child))
                n += 1
    return n
