"""A Llama-family decoder in plain PyTorch: SmolLM2, Llama 2/3, Mistral, Qwen2, Gemma 3.

Reads top to bottom: config, RMSNorm, RoPE, attention (GQA through scaled_dot_product_attention),
SwiGLU (GeGLU for Gemma) MLP, block, model. Gemma 3 adds, each behind its config field: norms of
the queries and keys, norms after attention and after the MLP, embeddings scaled by sqrt(dim),
and layers that alternate between a sliding window with their own RoPE base and global attention.
Module names follow the Hugging Face layout (`model.layers.N.self_attn.q_proj`), so HF safetensors
load without renaming and LoRA adapters export in peft's key naming.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from inteliplan.runtime.errors import ConfigError

SUPPORTED_ARCHS = ("llama", "mistral", "qwen2", "gemma3")
LAYER_TYPES = ("sliding_attention", "full_attention")  # Hugging Face's names


@dataclass
class ModelConfig:
    arch: str
    vocab_size: int
    dim: int
    n_layers: int
    n_heads: int
    n_kv_heads: int
    ffn_dim: int
    head_dim: int = 0  # 0 means dim // n_heads
    rope_theta: float = 10000.0
    norm_eps: float = 1e-5
    max_seq_len: int = 4096
    tie_embeddings: bool = False
    qkv_bias: bool = False
    sliding_window: int | None = None
    rope_scaling: dict | None = field(default=None)
    # Gemma 3 (all off for the Llama family):
    qk_norm: bool = False  # RMSNorm of each query and key head before RoPE
    post_norms: bool = False  # RMSNorm of the attention's and the MLP's outputs, before the residual add
    activation: str = "silu"  # the MLP's gate: "silu" (SwiGLU) or "gelu_tanh" (GeGLU)
    embed_scale: bool = False  # embeddings times sqrt(dim)
    attn_scalar: float | None = None  # queries scaled by attn_scalar ** -0.5 (None: head_dim ** -0.5)
    # Per layer: "sliding_attention" (the window, and `local_rope_theta`) or "full_attention".
    # Empty: every layer attends within `sliding_window` (None: everything), at `rope_theta`.
    layer_types: tuple[str, ...] = ()
    local_rope_theta: float | None = None
    # What loaders add to a checkpoint's norm weights: Gemma stores w and computes x * (1 + w).
    norm_offset: float = 0.0

    def __post_init__(self):
        if self.arch not in SUPPORTED_ARCHS:
            raise ConfigError(f"unsupported architecture {self.arch!r}; supported: {SUPPORTED_ARCHS}")
        if self.head_dim == 0:
            if self.dim % self.n_heads:
                raise ConfigError(f"dim {self.dim} is not divisible by n_heads {self.n_heads}")
            self.head_dim = self.dim // self.n_heads
        if self.n_heads % self.n_kv_heads:
            raise ConfigError(f"n_heads {self.n_heads} is not a multiple of n_kv_heads {self.n_kv_heads}")
        kind = (self.rope_scaling or {}).get("rope_type", (self.rope_scaling or {}).get("type"))
        if kind not in (None, "default", "linear", "llama3"):
            raise ConfigError(f"unsupported rope_scaling type {kind!r}")
        if self.activation not in ("silu", "gelu_tanh"):
            raise ConfigError(f"unsupported activation {self.activation!r}; supported: silu, gelu_tanh")
        self.layer_types = tuple(self.layer_types)
        if self.layer_types and (len(self.layer_types) != self.n_layers or set(self.layer_types) - set(LAYER_TYPES)):
            raise ConfigError(f"layer_types must name each of the {self.n_layers} layers one of {LAYER_TYPES}, "
                              f"not {self.layer_types}")

    def window(self, layer: int) -> int | None:
        """How far back layer `layer` attends (None: all the way)."""
        if self.layer_types and self.layer_types[layer] == "full_attention":
            return None
        return self.sliding_window

    def local_rope(self, layer: int) -> bool:
        """Does this layer rotate at the sliding layers' own base (`local_rope_theta`)?"""
        return self.local_rope_theta is not None and bool(self.layer_types) and \
            self.layer_types[layer] == "sliding_attention"


class RMSNorm(nn.Module):
    def __init__(self, dim: int, eps: float):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Normalise in fp32 like the reference implementations, then cast back. Written out: on
        # the CPU F.rms_norm is a composite of about ten small ops, and a decode step of a
        # 30-layer model calls it 61 times.
        h = x.float()
        h = h * torch.rsqrt(h.pow(2).mean(-1, keepdim=True) + self.eps)
        return self.weight * h.to(x.dtype)


def rope_frequencies(cfg: ModelConfig, local: bool = False) -> torch.Tensor:
    """Inverse frequencies, with the linear or Llama-3 scaling the config carries (`local`: the
    sliding layers' own base, unscaled)."""
    theta = cfg.local_rope_theta if local else cfg.rope_theta
    inv = 1.0 / theta ** (torch.arange(0, cfg.head_dim, 2, dtype=torch.float64) / cfg.head_dim)
    scaling = {} if local else cfg.rope_scaling or {}
    kind = scaling.get("rope_type", scaling.get("type"))
    if kind == "linear":
        inv = inv / scaling["factor"]
    elif kind == "llama3":
        factor, low, high = scaling["factor"], scaling["low_freq_factor"], scaling["high_freq_factor"]
        old_len = scaling["original_max_position_embeddings"]
        wavelen = 2 * math.pi / inv
        smooth = (old_len / wavelen - low) / (high - low)
        scaled = torch.where(wavelen > old_len / low, inv / factor, inv)
        mid = (wavelen <= old_len / low) & (wavelen >= old_len / high)
        inv = torch.where(mid, (1 - smooth) * inv / factor + smooth * inv, scaled)
    return inv.float()


def rope_cache(cfg: ModelConfig, length: int, local: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    t = torch.arange(length, dtype=torch.float32)
    freqs = torch.outer(t, rope_frequencies(cfg, local))
    emb = torch.cat([freqs, freqs], dim=-1)
    return emb.cos(), emb.sin()


def apply_rope(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """x: [B, H, T, D]; cos/sin: [T, D]. HF's rotate-half convention."""
    half = x.shape[-1] // 2
    rotated = torch.cat([-x[..., half:], x[..., :half]], dim=-1)
    return (x * cos + rotated * sin).to(x.dtype)


class KVCache:
    """Preallocated keys and values for one layer: [B, n_kv_heads, max_len, head_dim]."""

    def __init__(self, k: torch.Tensor, v: torch.Tensor):
        self.k, self.v = k, v

    @classmethod
    def empty(cls, batch: int, n_kv_heads: int, max_len: int, head_dim: int, dtype: torch.dtype,
              device: torch.device) -> KVCache:
        shape = (batch, n_kv_heads, max_len, head_dim)
        return cls(torch.zeros(shape, dtype=dtype, device=device), torch.zeros(shape, dtype=dtype, device=device))

    def update(self, start: int | torch.Tensor, k: torch.Tensor, v: torch.Tensor):
        if isinstance(start, torch.Tensor):
            # Tokens at tensor positions (Transformer.step): written in place, and attention reads
            # the whole cache, masked, so that no shape changes from one step to the next.
            self.k.index_copy_(2, start, k)
            self.v.index_copy_(2, start, v)
            return self.k, self.v
        end = start + k.shape[2]
        self.k[:, :, start:end] = k
        self.v[:, :, start:end] = v
        return self.k[:, :, :end], self.v[:, :, :end]


class Packing:
    """Sequences packed into one row, for training: a prefix they all continue (a template's
    system prompt, computed once), then each sequence's own tokens. The projections see the whole
    row, so their matmuls stay large (rows of a hundred tokens ran them at half the CPU's peak);
    attention runs per sequence, over the prefix and its own tokens, so that it costs what the
    sequences alone would and not the square of the row."""

    def __init__(self, prefix: int, lengths: tuple[int, ...]):
        self.prefix, self.lengths = prefix, lengths
        self.positions = torch.cat([torch.arange(prefix), *(torch.arange(prefix, prefix + n) for n in lengths)])
        self._masks: dict = {}

    def attend(self, q, k, v, window: int | None, sdpa) -> torch.Tensor:
        """`sdpa(q, k, v, mask)` for the prefix and for each sequence; q, k, v: [1, heads, T, D]."""
        p, out, o = self.prefix, [], self.prefix
        if p:
            out.append(sdpa(q[:, :, :p], k[:, :, :p], v[:, :, :p], self._mask(p, p, window, q.device)))
        for n in self.lengths:
            keys = torch.cat([k[:, :, :p], k[:, :, o:o + n]], 2)
            values = torch.cat([v[:, :, :p], v[:, :, o:o + n]], 2)
            out.append(sdpa(q[:, :, o:o + n], keys, values, self._mask(n, p + n, window, q.device)))
            o += n
        return torch.cat(out, 2)

    def _mask(self, t: int, total: int, window: int | None, device) -> torch.Tensor | None:
        key = (t, total, window)
        if key not in self._masks:
            self._masks[key] = attention_mask(t, total, window, device)
        return self._masks[key]


class Attention(nn.Module):
    def __init__(self, cfg: ModelConfig, window: int | None):
        super().__init__()
        self.cfg, self.window = cfg, window
        q_dim, kv_dim = cfg.n_heads * cfg.head_dim, cfg.n_kv_heads * cfg.head_dim
        self.q_proj = nn.Linear(cfg.dim, q_dim, bias=cfg.qkv_bias)
        self.k_proj = nn.Linear(cfg.dim, kv_dim, bias=cfg.qkv_bias)
        self.v_proj = nn.Linear(cfg.dim, kv_dim, bias=cfg.qkv_bias)
        self.o_proj = nn.Linear(q_dim, cfg.dim, bias=False)
        self.qkv: nn.Module | None = None  # q, k and v in one matmul, set by inference packing (quant.py)
        if cfg.qk_norm:
            self.q_norm = RMSNorm(cfg.head_dim, cfg.norm_eps)
            self.k_norm = RMSNorm(cfg.head_dim, cfg.norm_eps)

    def project(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Queries and keys side by side (RoPE rotates both, in one go), and the values."""
        kv_dim = self.cfg.n_kv_heads * self.cfg.head_dim
        if self.qkv is None:
            return torch.cat([self.q_proj(x), self.k_proj(x)], -1), self.v_proj(x)
        return self.qkv(x).split([self.cfg.n_heads * self.cfg.head_dim + kv_dim, kv_dim], -1)

    def forward(self, x, cos, sin, start: int | torch.Tensor, cache: KVCache | None,
                packing: Packing | None = None) -> torch.Tensor:
        b, t, _ = x.shape
        c = self.cfg
        qk, v = self.project(x)
        qk = qk.view(b, t, c.n_heads + c.n_kv_heads, c.head_dim)
        if c.qk_norm:
            q, k = qk.split([c.n_heads, c.n_kv_heads], 2)
            qk = torch.cat([self.q_norm(q), self.k_norm(k)], 2)
        qk = apply_rope(qk.transpose(1, 2), cos, sin)
        q, k = qk.split([c.n_heads, c.n_kv_heads], 1)
        v = v.view(b, t, c.n_kv_heads, c.head_dim).transpose(1, 2)
        if cache is not None:
            k, v = cache.update(start, k, v)
        if packing is not None:
            y = packing.attend(q, k, v, self.window, self.sdpa)
        else:
            at = start if isinstance(start, torch.Tensor) else None
            y = self.sdpa(q, k, v, attention_mask(t, k.shape[2], self.window, x.device, at))
        return self.o_proj(y.transpose(1, 2).reshape(b, t, -1))

    def sdpa(self, q, k, v, mask: torch.Tensor | None) -> torch.Tensor:
        """Attention of q over k, v; no mask means causal (or one query, which sees everything)."""
        c = self.cfg
        return F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, is_causal=mask is None and q.shape[2] > 1,
            enable_gqa=c.n_kv_heads != c.n_heads, scale=c.attn_scalar ** -0.5 if c.attn_scalar else None,
        )


def attention_mask(t: int, total: int, window: int | None, device,
                   at: torch.Tensor | None = None) -> torch.Tensor | None:
    """None when plain causal attention (or a single new token) is right; else a bool mask.

    Queries are the last `t` of `total` positions, or those at positions `at` (a tensor) over a
    whole preallocated cache. A mask is needed then, when a chunk is appended to a cache
    (the causal diagonal is offset) or when a sliding window limits the look-back.
    """
    if at is not None:
        q_pos = at[:, None]
    elif (t == total or t == 1) and (window is None or total <= window):
        return None
    else:
        q_pos = torch.arange(total - t, total, device=device)[:, None]
    k_pos = torch.arange(total, device=device)[None, :]
    mask = k_pos <= q_pos
    if window is not None:
        mask &= k_pos > q_pos - window
    return mask


def gelu_tanh(x: torch.Tensor) -> torch.Tensor:
    return F.gelu(x, approximate="tanh")


class MLP(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.gate_proj = nn.Linear(cfg.dim, cfg.ffn_dim, bias=False)
        self.up_proj = nn.Linear(cfg.dim, cfg.ffn_dim, bias=False)
        self.down_proj = nn.Linear(cfg.ffn_dim, cfg.dim, bias=False)
        self.gate_up: nn.Module | None = None  # gate and up in one matmul, set by inference packing
        self.act = F.silu if cfg.activation == "silu" else gelu_tanh

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.gate_up is None:
            return self.down_proj(self.act(self.gate_proj(x)) * self.up_proj(x))
        gate, up = self.gate_up(x).chunk(2, -1)
        return self.down_proj(self.act(gate) * up)


class Block(nn.Module):
    """Llama: x + attn(norm(x)), then x + mlp(norm(x)). Gemma 3 norms each output as well. The
    names are Hugging Face's for each, so that checkpoints load as they are: in Llama
    `post_attention_layernorm` is the MLP's input norm, in Gemma it norms the attention's output
    and `pre_feedforward_layernorm` is the MLP's input norm."""

    def __init__(self, cfg: ModelConfig, layer: int):
        super().__init__()
        self.input_layernorm = RMSNorm(cfg.dim, cfg.norm_eps)
        self.self_attn = Attention(cfg, cfg.window(layer))
        self.post_attention_layernorm = RMSNorm(cfg.dim, cfg.norm_eps)
        self.mlp = MLP(cfg)
        self.post_norms = cfg.post_norms
        if cfg.post_norms:
            self.pre_feedforward_layernorm = RMSNorm(cfg.dim, cfg.norm_eps)
            self.post_feedforward_layernorm = RMSNorm(cfg.dim, cfg.norm_eps)

    def forward(self, x, cos, sin, start: int | torch.Tensor, cache: KVCache | None,
                packing: Packing | None = None) -> torch.Tensor:
        if self.post_norms:
            x = x + self.post_attention_layernorm(
                self.self_attn(self.input_layernorm(x), cos, sin, start, cache, packing))
            return x + self.post_feedforward_layernorm(self.mlp(self.pre_feedforward_layernorm(x)))
        x = x + self.self_attn(self.input_layernorm(x), cos, sin, start, cache, packing)
        return x + self.mlp(self.post_attention_layernorm(x))


class Decoder(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        # Passing the weight skips normal_() init, which is slow on the meta device.
        weight = torch.empty(cfg.vocab_size, cfg.dim)
        self.embed_tokens = nn.Embedding(cfg.vocab_size, cfg.dim, _weight=weight)
        if self.embed_tokens.weight.device.type != "meta":
            nn.init.normal_(self.embed_tokens.weight)
        self.layers = nn.ModuleList(Block(cfg, i) for i in range(cfg.n_layers))
        self.norm = RMSNorm(cfg.dim, cfg.norm_eps)
        self.scale = cfg.dim ** 0.5 if cfg.embed_scale else None

    def embed(self, tokens: torch.Tensor) -> torch.Tensor:
        x = self.embed_tokens(tokens)
        # Gemma: times sqrt(dim), rounded to the weights' dtype first, as the reference does.
        return x if self.scale is None else x * torch.tensor(self.scale, dtype=x.dtype)


class Transformer(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.model = Decoder(cfg)
        self.lm_head = nn.Linear(cfg.dim, cfg.vocab_size, bias=False)
        if cfg.tie_embeddings:
            self.lm_head.weight = self.model.embed_tokens.weight
        # An int8 copy of the head for full-vocabulary steps, set by quant.pack_int4.
        self.lm_head_int8: nn.Module | None = None
        self.caches: list[KVCache] | None = None
        # Traces of `step` (generate.step_graph), dropped when modules are replaced (quant.pack_int4).
        self.step_graphs: dict = {}
        self.set_rope()

    def set_rope(self) -> None:
        """The RoPE tables, of the global base and (Gemma 3) of the sliding layers' own."""
        cfg = self.cfg
        cos, sin = rope_cache(cfg, cfg.max_seq_len)
        self.register_buffer("rope_cos", cos, persistent=False)
        self.register_buffer("rope_sin", sin, persistent=False)
        if cfg.local_rope_theta is not None:
            cos, sin = rope_cache(cfg, cfg.max_seq_len, local=True)
            self.register_buffer("rope_cos_local", cos, persistent=False)
            self.register_buffer("rope_sin_local", sin, persistent=False)

    def setup_caches(self, batch: int, max_len: int, dtype: torch.dtype | None = None) -> None:
        if max_len > self.cfg.max_seq_len:
            raise ConfigError(f"{max_len} tokens exceed the model's context of {self.cfg.max_seq_len}")
        dtype = dtype or self.model.embed_tokens.weight.dtype
        c = self.cfg
        self.caches = [KVCache.empty(batch, c.n_kv_heads, max_len, c.head_dim, dtype, self.rope_cos.device)
                       for _ in range(c.n_layers)]

    def step(self, tokens: torch.Tensor, pos: torch.Tensor, *kv: torch.Tensor) -> torch.Tensor:
        """The final hidden states [T, dim] of tokens [1, T] at positions `pos` ([T], a tensor),
        given each layer's cached keys and values (k0, v0, k1, v1, ...), updated in place.
        No shape depends on the position, so generate.py captures this once per shape as a
        graph and replays it: a decode step is a few hundred small ops, and on a CPU running
        them one by one from Python costs as much as the ops themselves."""
        caches = [KVCache(k, v) for k, v in zip(kv[::2], kv[1::2], strict=True)]
        x = self.model.embed(tokens)
        return self.model.norm(self.run_layers(x, 0, len(self.model.layers), pos, caches=caches))[0]

    def hidden(self, tokens: torch.Tensor, start: int = 0, use_cache: bool = False) -> torch.Tensor:
        """Final-norm hidden states [B, T, dim] for tokens at positions start..start+T-1."""
        x = self.model.embed(tokens)
        return self.model.norm(self.run_layers(x, 0, len(self.model.layers), start, use_cache))

    def run_layers(self, x: torch.Tensor, first: int, last: int, start: int | torch.Tensor = 0,
                   use_cache: bool = False, caches: list[KVCache] | None = None,
                   packing: Packing | None = None) -> torch.Tensor:
        """Residual stream through layers first..last-1 (the trainer caches a frozen bottom);
        `packing` gives each token of a packed training row its position and what it attends to."""
        t = x.shape[1]
        if packing is not None:
            at = packing.positions
        else:
            at = start if isinstance(start, torch.Tensor) else slice(start, start + t)
        rope = [(self.rope_cos[at].to(x.dtype), self.rope_sin[at].to(x.dtype))]
        if self.cfg.local_rope_theta is not None:
            rope.append((self.rope_cos_local[at].to(x.dtype), self.rope_sin_local[at].to(x.dtype)))
        if caches is None and use_cache:
            caches = self.caches
        for i in range(first, last):
            cos, sin = rope[1 if self.cfg.local_rope(i) else 0]
            x = self.model.layers[i](x, cos, sin, start, caches[i] if caches else None, packing)
        return x

    def forward(self, tokens: torch.Tensor, start: int = 0, use_cache: bool = False,
                last_only: bool = False) -> torch.Tensor:
        h = self.hidden(tokens, start, use_cache)
        return self.lm_head(h[:, -1:] if last_only else h)
