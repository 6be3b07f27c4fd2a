"""Generation as small pure functions over a model with a preallocated KV cache.

prefill -> (sample -> decode)* until an end token, a length limit, or the constraint says done.
A constraint (see constrained.py) masks the logits and may hand back forced tokens, which are fed
as one chunk without sampling (jump-forward).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import torch

from runtime.errors import ConfigError
from runtime.llm.model import Transformer
from runtime.llm.tokenizer import TextTokenizer


@dataclass(frozen=True)
class SamplingConfig:
    temperature: float = 0.0  # 0 means greedy
    top_p: float = 1.0
    max_new_tokens: int = 96
    seed: int | None = None

    def __post_init__(self):
        if self.temperature < 0:
            raise ConfigError("temperature must be >= 0")
        if not 0 < self.top_p <= 1:
            raise ConfigError("top_p must be in (0, 1]")
        if self.max_new_tokens < 1:
            raise ConfigError("max_new_tokens must be >= 1")


class Constraint(Protocol):
    def forced(self) -> list[int]: ...
    def candidates(self) -> torch.Tensor | None: ...
    def mask(self, logits: torch.Tensor) -> torch.Tensor: ...
    def advance(self, token: int) -> None: ...


@dataclass
class Generation:
    tokens: list[int]
    text: str
    prompt_tokens: int
    sampled: int = 0
    forced: int = 0
    prefill_s: float = 0.0
    decode_s: float = 0.0
    stopped: str = "end"  # end | length


@dataclass
class PrefixCache:
    """Keys and values of a prompt prefix shared by many queries (the system message)."""

    tokens: list[int]
    kv: list[tuple[torch.Tensor, torch.Tensor]]


@torch.inference_mode()
def build_prefix_cache(model: Transformer, tokens: list[int]) -> PrefixCache:
    model.setup_caches(1, len(tokens))
    forward_chunk(model, tokens, 0)
    kv = [(c.k.clone(), c.v.clone()) for c in model.caches]
    model.caches = None
    return PrefixCache(list(tokens), kv)


def _restore_prefix(model: Transformer, prompt: list[int], prefix: PrefixCache | None) -> int:
    """Copy a matching prefix into the fresh cache; returns how many prompt tokens it covers."""
    n = len(prefix.tokens) if prefix else 0
    if not n or prompt[:n] != prefix.tokens or n >= len(prompt):
        return 0
    for cache, (k, v) in zip(model.caches, prefix.kv, strict=True):
        cache.k[:, :, :n] = k
        cache.v[:, :, :n] = v
    return n


@torch.inference_mode()
def forward_hidden(model: Transformer, tokens: list[int], start: int) -> torch.Tensor:
    """Feed tokens at positions start.. into the cache; return the last position's hidden state."""
    x = torch.tensor([tokens], dtype=torch.long, device=model.rope_cos.device)
    return model.hidden(x, start=start, use_cache=True)[0, -1]


def forward_chunk(model: Transformer, tokens: list[int], start: int) -> torch.Tensor:
    """Like forward_hidden, but the last position's full logits."""
    with torch.inference_mode():
        return model.lm_head(forward_hidden(model, tokens, start)).float()


@torch.inference_mode()
def next_token(model: Transformer, hidden: torch.Tensor, cfg: SamplingConfig, gen,
               constraint: Constraint | None) -> int:
    """Sample the next token. Inside a constrained plan only the allowed rows of the LM head are
    computed (a few hundred of ~49k), which is exact: the masked rows would be -inf anyway."""
    ids = constraint.candidates() if constraint else None
    if ids is not None:
        logits = (model.lm_head.weight[ids] @ hidden).float()
        return int(ids[sample(logits, cfg, gen)])
    logits = model.lm_head(hidden).float()
    if constraint:
        logits = constraint.mask(logits)
    return sample(logits, cfg, gen)


def sample(logits: torch.Tensor, cfg: SamplingConfig, gen: torch.Generator | None) -> int:
    if cfg.temperature == 0:
        return int(torch.argmax(logits))
    probs = torch.softmax(logits / cfg.temperature, dim=-1)
    if cfg.top_p < 1:
        sorted_p, idx = torch.sort(probs, descending=True)
        keep = torch.cumsum(sorted_p, 0) - sorted_p < cfg.top_p
        probs = torch.zeros_like(probs).scatter_(0, idx[keep], sorted_p[keep])
    return int(torch.multinomial(probs, 1, generator=gen))


def generate(
    model: Transformer, tokenizer: TextTokenizer, prompt: list[int], cfg: SamplingConfig,
    constraint: Constraint | None = None, on_text: Callable[[str], None] | None = None,
    prefix: PrefixCache | None = None,
) -> Generation:
    gen = torch.Generator().manual_seed(cfg.seed) if cfg.seed is not None else None
    forced = constraint.forced() if constraint else []
    total = len(prompt) + len(forced) + cfg.max_new_tokens + 1
    model.setup_caches(1, min(total, model.cfg.max_seq_len))
    stream = tokenizer.stream()
    out: list[int] = list(forced)
    t0 = time.perf_counter()
    done = _restore_prefix(model, prompt, prefix)
    hidden = forward_hidden(model, prompt[done:] + forced, done)
    pos = len(prompt) + len(forced)
    result = Generation([], "", len(prompt), forced=len(forced), prefill_s=time.perf_counter() - t0)
    _emit(stream, tokenizer, forced, on_text)
    t1 = time.perf_counter()
    result.stopped = "length"
    while len(out) < cfg.max_new_tokens:
        token = next_token(model, hidden, cfg, gen, constraint)
        if token in tokenizer.eos_ids:
            result.stopped = "end"
            break
        chunk = [token]
        if constraint:
            constraint.advance(token)
            chunk += constraint.forced()
        out += chunk
        result.sampled += 1
        result.forced += len(chunk) - 1
        _emit(stream, tokenizer, chunk, on_text)
        hidden = forward_hidden(model, chunk, pos)
        pos += len(chunk)
    result.decode_s = time.perf_counter() - t1
    result.tokens, result.text = out, tokenizer.decode(out)
    model.caches = None
    return result


def _emit(stream, tokenizer: TextTokenizer, tokens: list[int], on_text) -> None:
    if on_text is None:
        return
    for t in tokens:
        piece = stream.step(tokenizer.tk, t)
        if piece:
            on_text(piece)
