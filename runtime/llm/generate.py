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
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Protocol

import torch

from inteliplan.runtime.errors import ConfigError
from inteliplan.runtime.llm.drafts import DraftTable
from inteliplan.runtime.llm.model import Transformer
from inteliplan.runtime.llm.tokenizer import TextStream, TextTokenizer


@dataclass(frozen=True)
class SamplingConfig:
    temperature: float = 0.0  # 0 means greedy
    top_p: float = 1.0
    max_new_tokens: int = 96
    seed: int | None = None
    # Greedy only: finish the best plan and the best message and keep the likelier (see
    # _kind_starts); False settles the kind on the first token, like plain greedy decoding.
    compare_kinds: bool = True
    # Greedy with a constraint only: after the greedy reply, finish up to this many of the
    # passed-over tokens whose score so far still beats it, best first (see `search`).
    detours: int = 0
    # The most decode forwards the revisits may spend in all (None: no limit); once spent, the
    # best reply so far stands. A hard bound on the search's time, whatever the request.
    search_forwards: int | None = None
    # The most wall-clock seconds a query may run before the search stops (None: no limit): no
    # revisit starts after it, and one still running is dropped, so the best finished reply
    # stands. The greedy reply always finishes. Unlike the forwards budget it depends on the
    # machine: for onboard use, where a reply is due in time whatever the load.
    search_seconds: float | None = None
    # The most wall-clock seconds the whole reply may take, the greedy one included (None: no
    # limit). Past it decoding stops where it is and the reply is unfinished (stopped
    # "timeout"): on a robot a reply that comes too late is a failure to report, not to wait for.
    reply_seconds: float | None = None

    def __post_init__(self):
        if self.temperature < 0:
            raise ConfigError("temperature must be >= 0")
        if self.detours < 0:
            raise ConfigError("detours must be >= 0")
        if self.search_forwards is not None and self.search_forwards < 0:
            raise ConfigError("search_forwards must be >= 0 (or None: no limit)")
        if self.search_seconds is not None and self.search_seconds < 0:
            raise ConfigError("search_seconds must be >= 0 (or None: no limit)")
        if self.reply_seconds is not None and self.reply_seconds <= 0:
            raise ConfigError("reply_seconds must be > 0 (or None: no limit)")
        if not 0 < self.top_p <= 1:
            raise ConfigError("top_p must be in (0, 1]")
        if self.max_new_tokens < 1:
            raise ConfigError("max_new_tokens must be >= 1")


class Constraint(Protocol):
    def forced(self) -> list[int]: ...
    def fork(self) -> Constraint: ...
    def start_kinds(self) -> dict[str, list[int]]: ...
    def candidates(self) -> torch.Tensor | None: ...
    def scope(self, ids: torch.Tensor) -> torch.Tensor: ...
    def mask(self, logits: torch.Tensor) -> torch.Tensor: ...
    def advance(self, token: int) -> None: ...
    def done(self) -> bool: ...
    def end_penalty(self) -> float: ...


@dataclass
class Generation:
    tokens: list[int]
    text: str
    prompt_tokens: int
    sampled: int = 0
    forced: int = 0
    prefill_s: float = 0.0
    decode_s: float = 0.0
    stopped: str = "end"  # end | length | timeout (| pruned, for an alternative only)
    score: float = 0.0  # summed log-probability of the sampled tokens (under the constraint)
    forwards: int = 0  # decode forwards, alternatives included
    cached: int = 0  # prompt tokens whose keys and values came from the prefix cache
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
    """Copy the cached keys and values of the tokens the prompt shares with the prefix, from the
    start on, into the fresh cache (a causal model's keys at a position depend only on the tokens
    up to it); returns how many prompt tokens that covers, leaving at least one to feed."""
    n, limit = 0, min(len(prefix.tokens), len(prompt) - 1) if prefix else 0
    while n < limit and prompt[n] == prefix.tokens[n]:
        n += 1
    if n:
        for cache, (k, v) in zip(model.caches, prefix.kv, strict=True):
            cache.k[:, :, :n] = k[:, :, :n]
            cache.v[:, :, :n] = v[:, :, :n]
    return n


def forward_hidden(model: Transformer, tokens: list[int], start: int) -> torch.Tensor:
    """Feed tokens at positions start.. into the cache (eagerly); the last position's hidden state."""
    return feed(model, tokens, start, graph=False)[-1]


# Chunks of up to this many tokens (the next token and a draft, see drafts.py) run through the
# captured step graph: a forward of 4 tokens costs about 1.4 times a forward of one. It must stay
# below quant.DENSE_ROWS, so that every such chunk takes the int4 branch the graph was traced in.
GRAPH_ROWS = 4


@torch.inference_mode()
def feed(model: Transformer, tokens: list[int], start: int, graph: bool = True) -> torch.Tensor:
    """The hidden state [T, dim] at each of the tokens fed at positions start..; a chunk of up to
    GRAPH_ROWS tokens goes through the captured step graph (`graph`), longer ones run eagerly."""
    if len(tokens) > GRAPH_ROWS or not graph:
        x = torch.tensor([tokens], dtype=torch.long, device=model.rope_cos.device)
        return model.hidden(x, start=start, use_cache=True)[0]
    device = model.rope_cos.device
    kv = [t for c in model.caches for t in (c.k, c.v)]
    pos = torch.arange(start, start + len(tokens), device=device)
    args = (torch.tensor([tokens], dtype=torch.long, device=device), pos, *kv)
    return step_graph(model, args)(*args)


@torch.inference_mode()
def capture_steps(model: Transformer) -> None:
    """Capture the step graph ahead of the first query, and run it a few times: TorchScript
    profiles a graph's first runs and optimizes it after them, which takes about a second."""
    model.setup_caches(1, 2 * GRAPH_ROWS)
    for rows in (1, GRAPH_ROWS) * 3:
        feed(model, [0] * rows, 0)
    model.caches = None


def step_graph(model: Transformer, args: tuple) -> Callable[..., torch.Tensor]:
    """`model.step` captured as a TorchScript trace, once per dtype and device, and kept on the
    model. The trace replays the ops without the Python between them, which makes a decode step
    of SmolLM2-135M 1.7x faster on 2 CPU cores (bench/llm.py).
    - Nothing in `step` branches on the number of tokens or the cache's length, so the one trace
      serves every chunk of up to GRAPH_ROWS tokens and every cache (tested against the eager
      forward); only Int4Linear's dense branch depends on the rows (see GRAPH_ROWS).
    - It shares the model's parameters, so it follows in-place changes to them;
      quant.pack_int4, which replaces modules, drops it.
    - Not torch.compile: it would fuse more, but its compile time is far beyond a query's for
      about the same step."""
    key = (args[2].dtype, args[2].device)
    graphs = model.step_graphs
    if key not in graphs:
        from inteliplan.runtime.llm.quant import DENSE_ROWS

        if GRAPH_ROWS >= DENSE_ROWS:
            raise ConfigError(f"GRAPH_ROWS ({GRAPH_ROWS}) must be below quant.DENSE_ROWS ({DENSE_ROWS})")
        with warnings.catch_warnings():
            # torch.jit.trace is deprecated in favour of torch.compile and torch.export; with
            # torch pinned (constraints.txt) it is the one that is fast here (see above).
            warnings.simplefilter("ignore")
            graphs[key] = torch.jit.trace_module(model, {"step": args}, check_trace=False).step
    return graphs[key]


def forward_chunk(model: Transformer, tokens: list[int], start: int) -> torch.Tensor:
    """Like forward_hidden, but the last position's full logits."""
    with torch.inference_mode():
        return full_logits(model, forward_hidden(model, tokens, start))


# Where the head's int8 copy gave the logits, the rows within this many logits of its best are
# computed again in fp32. The copy's error is below 1 logit on SmolLM2 (max 0.65 over a prompt's
# positions, tests/runtime/llm/test_smollm2.py), so the token the fp32 head would rank first is
# among them, and greedy decoding picks the token the fp32 head picks.
EXACT_MARGIN = 3.0


def full_logits(model: Transformer, hidden: torch.Tensor) -> torch.Tensor:
    """Every next-token logit for one position's hidden state [dim], in fp32: from the head's int8
    copy where there is one (quant.Int8Head), with its best rows exact."""
    if model.lm_head_int8 is None:
        return model.lm_head(hidden).float()
    logits = model.lm_head_int8(hidden)
    best = (logits >= logits.max() - EXACT_MARGIN).nonzero().squeeze(-1)
    logits[best] = (model.lm_head.weight[best] @ hidden).float()
    return logits


Scored = tuple[torch.Tensor, torch.Tensor, torch.Tensor]  # allowed ids, their logits, the normaliser


@torch.inference_mode()
def scored_candidates(model: Transformer, hidden: torch.Tensor, constraint: Constraint | None) -> Scored | None:
    """Inside a constrained plan: the allowed ids, their logits, and the log-normaliser over them
    and the tokens only a plan's preconditions cut (so a token the grammar forces scores 0).
    Only those rows of the LM head are computed (a few hundred of ~49k), which is exact: the
    masked rows would be -inf anyway. None where the full vocabulary is needed."""
    ids = constraint.candidates() if constraint else None
    if ids is None:
        return None
    logits = (model.lm_head.weight[constraint.scope(ids)] @ hidden).float()  # ids first, then the cut
    return ids, logits[: len(ids)], torch.logsumexp(logits, -1)


@torch.inference_mode()
def next_token(model: Transformer, hidden: torch.Tensor, cfg: SamplingConfig, gen,
               constraint: Constraint | None, scored: Scored | None) -> tuple[int, float]:
    """Sample the next token; also its log-probability under the constraint. `scored`: what
    `scored_candidates` gives for this state."""
    if scored is not None:
        ids, logits, norm = scored
        k = sample(logits, cfg, gen)
        return int(ids[k]), float(logits[k] - norm)
    logits = full_logits(model, hidden)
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
    forwards: int = 0  # decode forwards run (a draft rides along with the token before it)


@dataclass
class Decoding:
    """What stays the same through one generate call."""

    model: Transformer
    tokenizer: TextTokenizer
    cfg: SamplingConfig
    gen: torch.Generator | None = None
    drafts: DraftTable | None = None
    stream: TextStream | None = None  # where text is streamed
    on_text: Callable[[str], None] | None = None
    detours: list[Detour] | None = None  # None: not searching
    stops: frozenset[int] = frozenset()  # tokens that end the reply like the end token
    cached: list[int] = field(default_factory=list)  # reply tokens in the KV cache, from `start`
    start: int = 0  # the cache position of the reply's first token
    deadline: float | None = None  # perf_counter time after which the search revisits no more
    # Where set (the reply's hard budget; for the search's revisits, `deadline`), a branch still
    # running at this perf_counter time stops ("timeout") and is not a finished reply.
    cutoff: float | None = None


@dataclass
class Detour:
    """A token greedy decoding passed over: where it stood and what it would score."""

    score: float  # of the reply so far with this token
    prefix: list[int]  # the reply's tokens before it
    prefix_score: float
    hidden: torch.Tensor  # the state it is read from
    constraint: Constraint  # before it
    token: int
    logp: float


def generate(
    model: Transformer, tokenizer: TextTokenizer, prompt: list[int], cfg: SamplingConfig,
    constraint: Constraint | None = None, on_text: Callable[[str], None] | None = None,
    prefix: PrefixCache | None = None, drafts: DraftTable | None = None,
) -> Generation:
    """`drafts` (greedy only) lets the decoder check guessed continuations; the reply is the
    same as without them (see drafts.py)."""
    gen = torch.Generator().manual_seed(cfg.seed) if cfg.seed is not None else None
    forced = constraint.forced() if constraint else []
    total = len(prompt) + len(forced) + cfg.max_new_tokens + GRAPH_ROWS
    model.setup_caches(1, min(total, model.cfg.max_seq_len))
    pos, budget = len(prompt) + len(forced), cfg.max_new_tokens - len(forced)
    searching = constraint is not None and cfg.temperature == 0 and cfg.detours > 0
    # A reply is one line: unconstrained, a newline ends it (the grammar never allows one).
    stops = line_breaks(tokenizer) if constraint is None else frozenset()
    t0 = time.perf_counter()
    hard = None if cfg.reply_seconds is None else t0 + cfg.reply_seconds
    soft = None if cfg.search_seconds is None else t0 + cfg.search_seconds
    d = Decoding(model, tokenizer, cfg, gen, drafts, tokenizer.stream(), on_text,
                 [] if searching else None, stops, start=pos,
                 deadline=min((x for x in (soft, hard) if x is not None), default=None), cutoff=hard)
    done = _restore_prefix(model, prompt, prefix)
    hidden = forward_hidden(model, prompt[done:] + forced, done)
    result = Generation([], "", len(prompt), forced=len(forced), prefill_s=time.perf_counter() - t0, cached=done)
    _emit(d, forced)
    t1 = time.perf_counter()
    before = (prompt + forced)[-8:]
    if searching:
        best = search(d, hidden, budget, constraint, before)
        _emit(d, best.tokens)  # streamed once the search has settled
    else:
        best = decode(d, hidden, pos, budget, constraint, before=before)
    result.decode_s = time.perf_counter() - t1
    result.sampled, result.forced, result.stopped = best.sampled, result.forced + best.forced, best.stopped
    result.score, result.forwards = best.score, best.forwards
    result.alternatives = [(tokenizer.decode(forced + toks), score) for toks, score in best.alternatives]
    result.tokens = forced + best.tokens
    result.text = tokenizer.decode(result.tokens)
    model.caches = None
    return result


@lru_cache(maxsize=4)
def line_breaks(tokenizer: TextTokenizer) -> frozenset[int]:
    """The tokens whose text holds a line break."""
    return frozenset(i for i in range(tokenizer.vocab_size)
                     if "\n" in tokenizer.decode([i]))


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
    logits = (model.lm_head.weight[constraint.scope(ids)] @ hidden).float()
    logp = logits[: len(ids)] - torch.logsumexp(logits, -1)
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
def decode(d: Decoding, hidden: torch.Tensor, pos: int, budget: int, constraint: Constraint | None,
           first: tuple[int, float] | None = None, bound: float = -math.inf,
           before: list[int] | None = None, origin: Branch | None = None) -> Branch:
    """The decode loop from one position: pick a token (or take `first`), feed it with the tokens
    the constraint then forces, repeat until the end token or the budget.
    - Where the reply may still become a plan or a message (greedy with compare_kinds), each
      kind is finished from here and the likelier is kept. A branch stops ("pruned") once its
      score falls below `bound`, another branch's finished score: log-probabilities only add up
      downwards, so it could not win any more.
    - With drafts (greedy), a guessed continuation is fed along and checked token by token
      against what this loop would have picked; the first miss is the next token anyway.
    `before`: the tokens before `pos`, where drafts are looked up. `origin`: the reply's tokens
    and score before `pos`, where passed-over tokens are noted (`Decoding.detours`)."""
    out, pending, origin = Branch(), None, origin or Branch()
    compare = constraint is not None and d.cfg.temperature == 0 and d.cfg.compare_kinds
    speculate = d.drafts is not None and d.cfg.temperature == 0
    before = list(before or [])
    while len(out.tokens) < budget and out.stopped == "length":
        if d.cutoff is not None and time.perf_counter() > d.cutoff:
            out.stopped = "timeout"
            break
        if pending is None:
            starts = _kind_starts(d.model, hidden, constraint) if compare and first is None else []
            if len(starts) > 1:
                return _best_branch(d, out, hidden, pos, budget, starts, bound, before, origin)
            token, logp = first if first is not None else _pick(d, hidden, constraint, origin, out)
            first, pending = None, _take(d, out, token, logp, constraint, bound)
            if pending is None:
                break
        room = min(GRAPH_ROWS - len(pending), budget - len(out.tokens))
        draft = d.drafts.propose(before + out.tokens, room) if speculate and room > 0 else []
        rows = feed(d.model, pending + draft, pos)
        d.cached[pos - d.start:] = pending + draft
        out.forwards += 1
        pos += len(pending)
        hidden, pending = rows[len(pending) - 1], None
        for k, guess in enumerate(draft):
            if len(out.tokens) >= budget or compare and len(constraint.start_kinds()) > 1:
                break  # the top of the loop takes it from `hidden`
            token, logp = _pick(d, hidden, constraint, origin, out)
            pending = _take(d, out, token, logp, constraint, bound)
            if pending is None or token != guess or len(pending) > 1:
                break  # stopped; or a miss, or forced tokens: these are fed next
            hidden, pending, pos = rows[len(rows) - len(draft) + k], None, pos + 1
    return out


def _pick(d: Decoding, hidden: torch.Tensor, constraint: Constraint | None, origin: Branch,
          out: Branch) -> tuple[int, float]:
    """The next token from a hidden state, the constraint advanced past it; when searching, its
    runners-up are noted from the same scores."""
    scored = scored_candidates(d.model, hidden, constraint)
    _note_detours(d, hidden, constraint, scored, origin, out)
    token, logp = next_token(d.model, hidden, d.cfg, d.gen, constraint, scored)
    if constraint and token in d.tokenizer.eos_ids:
        logp += constraint.end_penalty()  # an incomplete plan's end (constrained.INCOMPLETE_END)
    elif constraint:
        constraint.advance(token)
    return token, logp


def _take(d: Decoding, out: Branch, token: int, logp: float, constraint: Constraint | None,
          bound: float) -> list[int] | None:
    """Count a picked token into the branch; returns it with the tokens the constraint then
    forces (to be fed), or None where the branch ends here (out.stopped says why)."""
    out.score += logp
    if out.score < bound:
        out.stopped = "pruned"
        return None
    if token in d.tokenizer.eos_ids or token in d.stops:
        out.stopped = "end"
        return None
    chunk = [token, *(constraint.forced() if constraint else [])]
    out.tokens += chunk
    out.sampled += 1
    out.forced += len(chunk) - 1
    _emit(d, chunk)
    if constraint is not None and constraint.done():
        out.stopped = "end"  # the end token is forced: no forward needed to score it
        out.score += constraint.end_penalty()
        return None
    return chunk


def _best_branch(d: Decoding, out: Branch, hidden: torch.Tensor, pos: int, budget: int,
                 starts: list[tuple[int, float, Constraint]], bound: float, before: list[int],
                 origin: Branch) -> Branch:
    """Finish each start from here (each writes the cache from `pos` on and reads only what lies
    before, so they run one after the other on the same cache) and keep the likeliest."""
    quiet, left, branches = replace(d, stream=None), budget - len(out.tokens), []
    here = Branch(origin.tokens + out.tokens, origin.score + out.score)
    for tok, lp, c in starts:
        floor = max([bound - out.score, *(br.score for br in branches)])
        branches.append(decode(quiet, hidden, pos, left, c, (tok, lp), floor, before + out.tokens, here))
    best = max(branches, key=lambda br: (br.stopped != "timeout", br.score))  # a cut one is unfinished
    _emit(d, best.tokens)
    return Branch(out.tokens + best.tokens, out.score + best.score, out.sampled + best.sampled,
                  out.forced + best.forced, best.stopped,
                  [(out.tokens + br.tokens, out.score + br.score) for br in branches],
                  out.forwards + sum(br.forwards for br in branches))


# At most this many passed-over tokens are noted per step: the search revisits few anyway.
DETOURS_PER_STEP = 2


def _note_detours(d: Decoding, hidden: torch.Tensor, constraint: Constraint | None,
                  scored: Scored | None, origin: Branch, out: Branch) -> None:
    """Note the runners-up of the token about to be picked here (inside a plan, where the
    allowed tokens are a short list), scored as the pick is."""
    if d.detours is None or scored is None or len(scored[0]) < 2:
        return
    ids, logits, norm = scored
    logp = logits - norm
    top = torch.topk(logp, min(len(ids), DETOURS_PER_STEP + 1))
    prefix, base = origin.tokens + out.tokens, origin.score + out.score
    fork = constraint.fork()
    for lp, k in list(zip(top.values.tolist(), top.indices.tolist(), strict=True))[1:]:
        token = int(ids[k])
        lp += constraint.end_penalty() if token in d.tokenizer.eos_ids else 0.0
        d.detours.append(Detour(base + lp, prefix, base, hidden, fork, token, lp))


def search(d: Decoding, hidden: torch.Tensor, budget: int, constraint: Constraint,
           before: list[int]) -> Branch:
    """Greedy decoding, then up to `cfg.detours` revisits: the passed-over token whose score so
    far is highest, while it beats the best finished reply, is taken and the reply finished from
    it greedily (pruned once it falls below the best). Log-probabilities only add up downwards,
    so a detour below the best can never win. Why: the rules can cut the way a greedy plan was
    heading (`place` into a drawer it did not open), and its score collapses; a plan that opened
    the drawer first, passed over at the first action, scores far higher."""
    d = replace(d, stream=None)  # the lists in it are shared
    best = decode(d, hidden, d.start, budget, constraint, before=before)
    revisits, left = 0, d.cfg.search_forwards
    while (revisits < d.cfg.detours and d.detours and (left is None or left > 0)
           and (d.deadline is None or time.perf_counter() < d.deadline)):
        det = max(d.detours, key=lambda x: x.score)
        d.detours.remove(det)
        if det.score <= best.score:
            break
        revisits += 1
        if det.token in d.tokenizer.eos_ids:  # ending here was allowed: a finished reply already
            best = Branch(det.prefix, det.score, best.sampled, best.forced, "end", best.alternatives,
                          best.forwards)
            continue
        _restore_cache(d, det.prefix)
        c = det.constraint.fork()
        c.advance(det.token)
        # A forward feeds at least one token: a branch of `left` tokens spends at most `left`.
        room = budget - len(det.prefix) if left is None else min(left, budget - len(det.prefix))
        br = decode(replace(d, cutoff=d.deadline), det.hidden, d.start + len(det.prefix), room, c,
                    (det.token, det.logp), best.score - det.prefix_score, before + det.prefix,
                    Branch(det.prefix, det.prefix_score))
        if br.stopped == "end" and det.prefix_score + br.score > best.score:
            best = Branch(det.prefix + br.tokens, det.prefix_score + br.score, best.sampled + br.sampled,
                          best.forced + br.forced, "end", best.alternatives, best.forwards)
        best.forwards += br.forwards
        left = None if left is None else left - br.forwards
    return best


def _restore_cache(d: Decoding, prefix: list[int]) -> None:
    """Put `prefix` back into the cache where a later branch wrote over it."""
    same = 0
    while same < min(len(prefix), len(d.cached)) and prefix[same] == d.cached[same]:
        same += 1
    if same < len(prefix):
        feed(d.model, prefix[same:], d.start + same, graph=False)
        d.cached[same:] = prefix[same:]


def _emit(d: Decoding, tokens: list[int]) -> None:
    if d.on_text is None or d.stream is None:
        return
    for t in tokens:
        piece = d.stream.step(t)
        if piece:
            d.on_text(piece)
