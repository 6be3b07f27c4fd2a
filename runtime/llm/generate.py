"""Generation as small pure functions over a model with a preallocated KV cache.

prefill -> (sample -> decode)* until an end token, a length limit, or the constraint says done.
A constraint (see constrained.py) masks the logits and may hand back forced tokens, which are fed
as one chunk without sampling (jump-forward).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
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
    # Greedy only: finish the best plan and the best message and keep the likelier (see
    # _kind_starts); False settles the kind on the first token, like plain greedy decoding.
    compare_kinds: bool = True

    def __post_init__(self):
        if self.temperature < 0:
            raise ConfigError("temperature must be >= 0")
        if not 0 < self.top_p <= 1:
            raise ConfigError("top_p must be in (0, 1]")
        if self.max_new_tokens < 1:
            raise ConfigError("max_new_tokens must be >= 1")


class Constraint(Protocol):
    def forced(self) -> list[int]: ...
    def fork(self) -> Constraint: ...
    def start_kinds(self) -> dict[str, list[int]]: ...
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
    stopped: str = "end"  # end | length (| pruned, for an alternative only)
    score: float = 0.0  # summed log-probability of the sampled tokens (under the constraint)
    # With compare_kinds: each finished reply kind as (text, score); the likelier one is kept.
    alternatives: list[tuple[str, float]] = field(default_factory=list)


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


# Cache lengths are rounded up to a multiple of this, so that a few captured step graphs (one
# per length) serve every query.
CACHE_STEP = 256


def cache_length(model: Transformer, tokens: int) -> int:
    return min(-(-tokens // CACHE_STEP) * CACHE_STEP, model.cfg.max_seq_len)


@torch.inference_mode()
def feed(model: Transformer, tokens: list[int], start: int, graph: bool = True) -> torch.Tensor:
    """forward_hidden; a single token goes through the captured step graph (`graph`)."""
    if len(tokens) > 1 or not graph:
        return forward_hidden(model, tokens, start)
    device = model.rope_cos.device
    kv = [t for c in model.caches for t in (c.k, c.v)]
    args = (torch.tensor([tokens], device=device), torch.tensor([start], device=device), *kv)
    return step_graph(model, args)(*args)


def step_graph(model: Transformer, args: tuple) -> Callable[..., torch.Tensor]:
    """`model.step` captured as a TorchScript trace, once per cache shape, and kept on the
    model. The trace replays the ops without the Python between them, which halves a decode
    step of SmolLM2-135M on 2 CPU cores (bench/llm.py). It shares the model's parameters, so it
    follows in-place changes to them; quant.pack_int4, which replaces modules, drops it.
    torch.compile would fuse more, but it takes minutes to compile on such a CPU."""
    graphs = model.__dict__.setdefault("_step_graphs", {})
    key = (tuple(args[2].shape), args[2].dtype, args[2].device)
    if key not in graphs:
        with warnings.catch_warnings():
            # torch.jit.trace is deprecated in favour of torch.compile and torch.export; with
            # torch pinned (constraints.txt) it is the one that is fast here (see above).
            warnings.simplefilter("ignore")
            graphs[key] = torch.jit.trace_module(model, {"step": args}, check_trace=False).step
    return graphs[key]


def forward_chunk(model: Transformer, tokens: list[int], start: int) -> torch.Tensor:
    """Like forward_hidden, but the last position's full logits."""
    with torch.inference_mode():
        return model.lm_head(forward_hidden(model, tokens, start)).float()


@torch.inference_mode()
def next_token(model: Transformer, hidden: torch.Tensor, cfg: SamplingConfig, gen,
               constraint: Constraint | None) -> tuple[int, float]:
    """Sample the next token; also its log-probability under the constraint (renormalised over
    the allowed tokens, so a forced token would score 0). Inside a constrained plan only the
    allowed rows of the LM head are computed (a few hundred of ~49k), which is exact: the masked
    rows would be -inf anyway."""
    ids = constraint.candidates() if constraint else None
    if ids is not None:
        logits = (model.lm_head.weight[ids] @ hidden).float()
        k = sample(logits, cfg, gen)
        return int(ids[k]), float(torch.log_softmax(logits, -1)[k])
    logits = model.lm_head(hidden).float()
    if constraint:
        logits = constraint.mask(logits)
    token = sample(logits, cfg, gen)
    return token, float(torch.log_softmax(logits, -1)[token])


def sample(logits: torch.Tensor, cfg: SamplingConfig, gen: torch.Generator | None) -> int:
    if cfg.temperature == 0:
        return int(torch.argmax(logits))
    probs = torch.softmax(logits / cfg.temperature, dim=-1)
    if cfg.top_p < 1:
        sorted_p, idx = torch.sort(probs, descending=True)
        keep = torch.cumsum(sorted_p, 0) - sorted_p < cfg.top_p
        probs = torch.zeros_like(probs).scatter_(0, idx[keep], sorted_p[keep])
    return int(torch.multinomial(probs, 1, generator=gen))


@dataclass
class Branch:
    """One continuation from a decode position: its tokens and summed log-probability."""

    tokens: list[int] = field(default_factory=list)
    score: float = 0.0
    sampled: int = 0
    forced: int = 0
    stopped: str = "length"
    alternatives: list[tuple[list[int], float]] = field(default_factory=list)


def generate(
    model: Transformer, tokenizer: TextTokenizer, prompt: list[int], cfg: SamplingConfig,
    constraint: Constraint | None = None, on_text: Callable[[str], None] | None = None,
    prefix: PrefixCache | None = None,
) -> Generation:
    gen = torch.Generator().manual_seed(cfg.seed) if cfg.seed is not None else None
    forced = constraint.forced() if constraint else []
    total = len(prompt) + len(forced) + cfg.max_new_tokens + 1
    model.setup_caches(1, cache_length(model, total))
    stream = tokenizer.stream()
    t0 = time.perf_counter()
    done = _restore_prefix(model, prompt, prefix)
    hidden = forward_hidden(model, prompt[done:] + forced, done)
    result = Generation([], "", len(prompt), forced=len(forced), prefill_s=time.perf_counter() - t0)
    _emit(stream, tokenizer, forced, on_text)
    t1 = time.perf_counter()
    pos, budget = len(prompt) + len(forced), cfg.max_new_tokens - len(forced)
    best = decode(model, tokenizer, hidden, pos, budget, cfg, gen, constraint, stream, on_text)
    result.decode_s = time.perf_counter() - t1
    result.sampled, result.forced, result.stopped = best.sampled, result.forced + best.forced, best.stopped
    result.score = best.score
    result.alternatives = [(tokenizer.decode(forced + toks), score) for toks, score in best.alternatives]
    result.tokens = forced + best.tokens
    result.text = tokenizer.decode(result.tokens)
    model.caches = None
    return result


@torch.inference_mode()
def _kind_starts(model: Transformer, hidden: torch.Tensor,
                 constraint: Constraint) -> list[tuple[int, float, Constraint]]:
    """Where the reply may still become either a plan or a message: the best first token of each
    kind, its log-probability among all allowed tokens, and a constraint advanced past it.
    Greedy decoding would settle the kind on this one token; comparing the two finished
    replies by their whole probability lets the doubts later in a plan count too."""
    groups = constraint.start_kinds()
    if len(groups) < 2:
        return []
    ids = torch.tensor(sorted(t for members in groups.values() for t in members), dtype=torch.long)
    logp = torch.log_softmax((model.lm_head.weight[ids] @ hidden).float(), -1)
    score = dict(zip(ids.tolist(), logp.tolist(), strict=True))
    out = []
    for members in groups.values():
        tok = max(members, key=score.__getitem__)
        branch = constraint.fork()
        branch.advance(tok)
        out.append((tok, score[tok], branch))
    # The likelier start first: its finished score is the bound for the other, which is then
    # usually cut off at its first token, before any forward pass.
    return sorted(out, key=lambda s: -s[1])


@torch.inference_mode()
def decode(model: Transformer, tokenizer: TextTokenizer, hidden: torch.Tensor, pos: int, budget: int,
           cfg: SamplingConfig, gen, constraint: Constraint | None, stream=None, on_text=None,
           first: tuple[int, float] | None = None, bound: float = -math.inf) -> Branch:
    """The decode loop from one position: sample (or take `first`), feed, repeat until the end
    token or the budget. Where the reply may still become a plan or a message (greedy with
    compare_kinds), each kind is finished from here and the likelier is kept. A branch stops
    ("pruned") once its score falls below `bound`, another branch's finished score: log-
    probabilities only add up downwards, so it could not win any more."""
    out = Branch()
    compare = constraint is not None and cfg.temperature == 0 and cfg.compare_kinds
    while len(out.tokens) < budget:
        starts = _kind_starts(model, hidden, constraint) if compare and first is None else []
        if len(starts) > 1:
            # Each branch writes the cache from `pos` on and reads only what lies before, so
            # they run one after the other on the same cache.
            left, branches = budget - len(out.tokens), []
            for tok, lp, c in starts:
                floor = max([bound - out.score, *(br.score for br in branches)])
                branches.append(decode(model, tokenizer, hidden, pos, left, cfg, gen, c,
                                       first=(tok, lp), bound=floor))
            best = max(branches, key=lambda br: br.score)
            if stream is not None:
                _emit(stream, tokenizer, best.tokens, on_text)
            return Branch(out.tokens + best.tokens, out.score + best.score, out.sampled + best.sampled,
                          out.forced + best.forced, best.stopped,
                          [(out.tokens + br.tokens, out.score + br.score) for br in branches])
        if first is not None:
            (token, logp), first = first, None
        else:
            token, logp = next_token(model, hidden, cfg, gen, constraint)
            if constraint and token not in tokenizer.eos_ids:
                constraint.advance(token)
        out.score += logp
        if out.score < bound:
            out.stopped = "pruned"
            break
        if token in tokenizer.eos_ids:
            out.stopped = "end"
            break
        chunk = [token, *(constraint.forced() if constraint else [])]
        out.tokens += chunk
        out.sampled += 1
        out.forced += len(chunk) - 1
        if stream is not None:
            _emit(stream, tokenizer, chunk, on_text)
        hidden = feed(model, chunk, pos)
        pos += len(chunk)
    return out


def _emit(stream, tokenizer: TextTokenizer, tokens: list[int], on_text) -> None:
    if on_text is None:
        return
    for t in tokens:
        piece = stream.step(tokenizer.tk, t)
        if piece:
            on_text(piece)
