"""4-bit weights for CPU inference: one `Int4Linear` plus two free functions.

Why: decoding one token reads every weight once, so on a 2-core CPU it is bound by memory
traffic. fp32 weights are 425 MB per token for SmolLM2-135M; packed 4-bit weights are 53 MB, and
torch's `_weight_int4pack_mm_for_cpu` kernel (bf16 activations, fp32 accumulation) runs the
decode GEMVs about 3x faster.

Why it loses almost nothing for the default base: the GGUF ships its projections as Q4_1, that is
4-bit codes in groups of 32 with a scale and a minimum per group. Such a group's own minimum and
maximum are codes 0 and 15, so re-deriving scale and minimum from the dequantized weights gives the
GGUF's codes back; only the scale and offset are rounded to bf16 for the kernel.

The adapter is not merged into the packed weights (its small update would drown in the 4-bit
steps): it runs beside them in fp32 as a low-rank delta, like an unmerged LoRALinear.
"""

from __future__ import annotations

import torch
from torch import nn

from inteliplan.runtime.errors import ConfigError

GROUP = 32
# Chunks of at least this many rows (a prompt's prefill) take a dense fp32 copy of the same 4-bit
# weights: the kernel is tuned for few rows. Where the crossover lies depends on the CPU: with
# AMX, dense is the faster from about 8 rows; without, the kernel stays faster up to about 16
# (bench/llm.py measures the query on the host it runs on; docs/experiments.md has both hosts).
# Memory: 425 MB more for 135M.
DENSE_ROWS = 8 if torch.cpu._is_amx_tile_supported() else 16
_INNER_K_TILES = 2  # the kernel's packing parameter; 2 suits K = 576 and 1536


Delta = tuple[torch.Tensor, torch.Tensor, float]  # LoRA's (A [r, in], B [out, r], scaling)


class Int4Linear(nn.Module):
    """y = x W^T + b + scaling * B A x, with W packed as 4-bit codes in groups of GROUP inputs."""

    def __init__(self, packed: torch.Tensor, scales_zeros: torch.Tensor, in_features: int,
                 out_features: int, bias: torch.Tensor | None = None, lora: Delta | None = None,
                 dense: torch.Tensor | None = None):
        super().__init__()
        self.in_features, self.out_features = in_features, out_features
        self.register_buffer("packed", packed)
        self.register_buffer("scales_zeros", scales_zeros)
        # The same weights, dequantized and stored [in, out], for chunks of many rows. Why
        # transposed: at 4 to 40 rows a plain x @ W_t runs 2 to 4 times faster than
        # F.linear(x, W) on this CPU (the BLAS picks another path for a transposed operand).
        self.register_buffer("dense_t", dense)
        self.register_buffer("bias", None if bias is None else bias.float())
        a, b, scaling = lora if lora is not None else (None, None, 0.0)
        # Kept transposed, with the scaling folded in: two plain matmuls a call, no copies.
        self.register_buffer("lora_At", None if a is None else a.float().t().contiguous())
        self.register_buffer("lora_Bt", None if b is None else (b.float() * scaling).t().contiguous())

    @classmethod
    @torch.no_grad()
    def from_weight(cls, weight: torch.Tensor, bias: torch.Tensor | None = None,
                    lora: Delta | None = None, dense: bool = True) -> Int4Linear:
        codes, scales_zeros = quantize(weight.detach().float())
        packed = torch.ops.aten._convert_weight_to_int4pack_for_cpu(codes, _INNER_K_TILES)
        full = dequantize(codes, scales_zeros).t().contiguous() if dense else None
        return cls(packed, scales_zeros, weight.shape[1], weight.shape[0], bias, lora, full)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        flat = x.reshape(-1, self.in_features)
        if self.dense_t is not None and flat.shape[0] >= DENSE_ROWS:
            y = (flat.float() @ self.dense_t).to(x.dtype)
        else:
            y = torch.ops.aten._weight_int4pack_mm_for_cpu(
                flat.to(torch.bfloat16), self.packed, GROUP, self.scales_zeros).to(x.dtype)
        if self.bias is not None:
            y = y + self.bias.to(y.dtype)
        if self.lora_At is not None:
            y = torch.addmm(y, flat.float() @ self.lora_At, self.lora_Bt)
        return y.view(*x.shape[:-1], self.out_features)


class Int8Head(nn.Module):
    """An int8 copy of the LM head (one scale per row) for the steps that need every logit
    (unconstrained decoding, free text). Why: a full fp32 head reads 113 MB a token for SmolLM2's
    49k rows, a third of an int4 decode step; int8 reads a quarter of that, and torch's int8 kernel
    takes bf16 activations (bench/llama_peer.py measures the decode). The dense fp32 head stays:
    the constrained decoder computes its allowed rows from it, and `generate.full_logits` computes
    the best rows again from it, so that greedy decoding picks the tokens the fp32 head picks."""

    def __init__(self, codes: torch.Tensor, scales: torch.Tensor):
        super().__init__()
        self.register_buffer("codes", codes)
        self.register_buffer("scales", scales)

    @classmethod
    @torch.no_grad()
    def from_weight(cls, weight: torch.Tensor) -> Int8Head:
        w = weight.detach().float()
        scales = (w.abs().amax(1) / 127).clamp_min(torch.finfo(torch.float32).tiny)
        codes = (w / scales[:, None]).round().clamp(-127, 127).to(torch.int8)
        return cls(codes.contiguous(), scales.to(torch.bfloat16))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        flat = x.reshape(-1, x.shape[-1]).to(torch.bfloat16)
        return torch._weight_int8pack_mm(flat, self.codes, self.scales).float().view(*x.shape[:-1], -1)


def quantize(w: torch.Tensor, group: int = GROUP) -> tuple[torch.Tensor, torch.Tensor]:
    """Asymmetric 4-bit codes [N, K] (int32, 0..15) and the kernel's scales and zeros
    [K / group, N, 2] (bf16), where w ≈ (code - 8) * scale + zero."""
    n, k = w.shape
    if k % group or n % 8:
        raise ConfigError(f"int4 weights: a {n}x{k} projection does not split into groups of {group}")
    g = w.view(n, k // group, group)
    lo, hi = g.amin(-1), g.amax(-1)
    scale = ((hi - lo) / 15).clamp_min(torch.finfo(torch.float32).tiny)
    codes = ((g - lo[..., None]) / scale[..., None]).round().clamp(0, 15).to(torch.int32)
    zero = lo + 8 * scale
    scales_zeros = torch.stack([scale.t(), zero.t()], -1).to(torch.bfloat16).contiguous()
    return codes.view(n, k), scales_zeros


def dequantize(codes: torch.Tensor, scales_zeros: torch.Tensor, group: int = GROUP) -> torch.Tensor:
    """The weights the kernel computes with (for checks and tests)."""
    n, k = codes.shape
    scale, zero = scales_zeros.float().unbind(-1)  # [K / group, N] each
    g = codes.view(n, k // group, group).float() - 8
    return (g * scale.t()[..., None] + zero.t()[..., None]).view(n, k)


@torch.no_grad()
def on_int4_grid(model: nn.Module, tol: float = 0.01) -> bool:
    """Are the decoder's projections 4-bit already (SmolLM2's Q4_1 GGUF), so that packing gives
    their own codes back? (The first, middle and last layers are checked: a GGUF's quantization
    types differ by tensor kind more than by layer.) Measured as the relative error of requantizing each: about 1e-3 for
    Q4_1 (the bf16 scales), about 0.1 for Gemma 3's Q5_0, Q6_K and Q8_0, which packing would
    coarsen (its perplexity rose 25-29 %; docs/experiments.md)."""
    layers = model.model.layers
    for layer in {id(m): m for m in (layers[0], layers[len(layers) // 2], layers[-1])}.values():
        for owner, names in ((layer.self_attn, ("q_proj", "k_proj", "v_proj", "o_proj")),
                             (layer.mlp, ("gate_proj", "up_proj", "down_proj"))):
            for name in names:
                w = getattr(owner, name).weight
                if w.shape[1] % GROUP or w.shape[0] % 8:  # no groups to pack into
                    return False
                w = w[:64].float()  # groups run along a row: a few rows (of three layers) tell, fast
                if (dequantize(*quantize(w)) - w).norm() > tol * w.norm():
                    return False
    return True


@torch.no_grad()
def pack_int4(model: nn.Module, lora: dict[str, Delta] | None = None, dense: bool = True) -> int:
    """Pack every decoder layer's projections 4-bit, in place, fusing q/k/v and gate/up into one
    matmul each (fewer, larger kernel calls); `lora` maps a module name to its delta. The LM head
    stays dense (the constrained decoder reads only a few of its rows) and gets an int8 copy for
    the full vocabulary (Int8Head). `dense` keeps a dequantized copy for prefill chunks
    (DENSE_ROWS). Returns the layers packed."""
    if model.lm_head.weight.device.type != "cpu":
        raise ConfigError("int4 weights run on the CPU kernel only; use fp32 or bf16 weights on a GPU")
    lora = dict(lora or {})
    model.step_graphs.clear()  # traced with the modules replaced here (generate.step_graph)
    for i, layer in enumerate(model.model.layers):
        attn, mlp, prefix = layer.self_attn, layer.mlp, f"model.layers.{i}"
        for owner, fused, parts, path in ((attn, "qkv", ("q_proj", "k_proj", "v_proj"), "self_attn"),
                                          (mlp, "gate_up", ("gate_proj", "up_proj"), "mlp")):
            names = [f"{prefix}.{path}.{p}" for p in parts]
            linears = [getattr(owner, p) for p in parts]
            setattr(owner, fused, _fuse(linears, [lora.pop(n, None) for n in names], dense))
            for p in parts:
                delattr(owner, p)
        for owner, path, name in ((attn, "self_attn", "o_proj"), (mlp, "mlp", "down_proj")):
            base = getattr(owner, name)
            delta = lora.pop(f"{prefix}.{path}.{name}", None)
            setattr(owner, name, Int4Linear.from_weight(base.weight, base.bias, delta, dense))
    if lora:
        raise ConfigError(f"int4 weights: the adapter adapts {sorted(lora)[0]}, which is not a decoder projection")
    model.lm_head_int8 = Int8Head.from_weight(model.lm_head.weight)
    return len(model.model.layers)


def _fuse(linears: list[nn.Linear], deltas: list[Delta | None], dense: bool) -> Int4Linear:
    """One Int4Linear for projections that read the same input, stacked along the output.
    Their LoRA deltas stack too: A along the rank, B block-diagonally, scaling folded into B."""
    weight = torch.cat([m.weight for m in linears])
    biases = [m.bias for m in linears]
    bias = torch.cat(biases) if all(b is not None for b in biases) else None
    if any(b is not None for b in biases) and bias is None:
        raise ConfigError("int4 weights: fused projections must all have a bias or none")
    present = [(k, d) for k, d in enumerate(deltas) if d is not None]
    if not present:
        return Int4Linear.from_weight(weight, bias, dense=dense)
    rows = [0, *torch.tensor([m.out_features for m in linears]).cumsum(0).tolist()]
    a = torch.cat([d[0].float() for _, d in present])
    b = torch.zeros(rows[-1], a.shape[0])
    col = 0
    for k, (da, db, scaling) in present:
        b[rows[k]:rows[k + 1], col:col + da.shape[0]] = db.float() * scaling
        col += da.shape[0]
    return Int4Linear.from_weight(weight, bias, (a, b, 1.0), dense)
