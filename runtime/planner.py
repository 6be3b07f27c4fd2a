"""The planner query: structured inputs -> prompt -> (constrained) LLM call -> parsed reply.

The LLM's output is untrusted text: it is parsed against the contract's grammar and validated
against this scene's names, never evaluated.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import torch

from inteliplan.runtime import contract as C
from inteliplan.runtime.contract.grammar import action_calls
from inteliplan.runtime.contract.round import MAX_ACTIONS, Preconditions, RoundRules
from inteliplan.runtime.errors import ConfigError, PlanValidationError, ReplyParseError
from inteliplan.runtime.grounding import Parts, unknown_request
from inteliplan.runtime.judgement import NO_PARTS, msg_prohibited
from inteliplan.runtime.llm.adapter import Adapter, adapter_deltas, apply_adapter, default_adapter_dir, read_adapter
from inteliplan.runtime.llm.constrained import ReplyConstraint, token_table
from inteliplan.runtime.llm.generate import PrefixCache, SamplingConfig, build_prefix_cache, capture_steps, generate
from inteliplan.runtime.llm.loading import LoadedModel, load_model
from inteliplan.runtime.llm.quant import on_int4_grid, pack_int4
from inteliplan.runtime.similarity import Guesser, SentenceEncoder
from inteliplan.runtime.template import Template
from inteliplan.runtime.threads import usable_cores

WEIGHTS = ("auto", "int4", "fp32")
GUESS = ("off", "minilm")


def reply_constraint(tokenizer, vocab: C.Vocabulary, budget: int, required: tuple[str, ...] = (),
                     messages: tuple[str, ...] | None = None, rules: Preconditions | None = None) -> ReplyConstraint:
    """The decoder's automaton for a scene: the contract's reply prefix, every call the scene's
    vocabulary allows, and the rules (without a round's: the hand and container rules, picks only
    of `required`); a plan ends only once it has acted on every object of `required`."""
    required = frozenset(required)
    pre = replace(rules, missing=required) if rules else Preconditions.hand_only(frozenset(vocab.containers), required)
    return ReplyConstraint(tokenizer, C.REPLY_PREFIX, action_calls(vocab), pre, budget, messages, MAX_ACTIONS)


def round_constraint(tokenizer, rules: RoundRules, budget: int) -> ReplyConstraint:
    """The automaton for one round, from the one object that holds its rules."""
    return reply_constraint(tokenizer, rules.vocab, budget, rules.required, rules.messages, rules.preconditions)


@dataclass(frozen=True)
class PlannerConfig:
    constrained: bool = True
    max_new_tokens: int = 160
    temperature: float = 0.0
    seed: int | None = None
    threads: int | None = None  # None: the cores this process may run on (threads.usable_cores)
    # int4: the decoder's projections packed 4-bit (the default GGUF base is 4-bit already; see
    # runtime/llm/quant.py); fp32: dense weights, the adapter merged in; auto: int4 where the
    # base's projections are on the 4-bit grid already (quant.on_int4_grid: SmolLM2), fp32
    # elsewhere (Gemma 3, whose 5- to 8-bit tensors packing would coarsen).
    weights: str = "auto"
    # Check the adapter's draft continuations along (greedy only): the same replies, fewer forwards.
    drafts: bool = True
    # Constrained greedy: revisit up to this many passed-over tokens (generate.search); 0: off.
    detours: int = 6
    # ... spending at most this many decode forwards on them per query (None: no limit).
    search_forwards: int | None = 48
    # ... and the search stops once the query has run this long, a running revisit included; the
    # greedy reply always finishes (None: no limit). On a robot a reply is due in time, and a
    # forward budget alone does not bound the time beside other work (bench/latency.py --load N
    # measures it). The price: on a slow or busy machine the search is cut sooner, so replies can
    # differ by machine; None gives replies that depend only on the inputs.
    search_seconds: float | None = 1.0
    # The whole reply's hard budget, the greedy reply included (None: no limit): past it the
    # query stops unfinished and says so (a planner failure), whatever the load. It stays above
    # the max query time that bench/latency.py --load 2 reports.
    reply_seconds: float | None = 10.0
    # The progress rules of constrained decoding (Preconditions): no wandering plans.
    progress: bool = True
    # Words the lists lack: where a request names no object, kind or place of the template, a
    # sentence encoder may name the kind or object it is closest to (runtime/similarity.py);
    # "off": the lists alone.
    guess: str = "minilm"

    def __post_init__(self):
        if self.weights not in WEIGHTS:
            raise ConfigError(f"weights: expected one of {', '.join(WEIGHTS)}, got {self.weights!r}")
        if self.max_new_tokens < 16:
            raise ConfigError("max_new_tokens must be >= 16")
        self.sampling()  # validates
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"threads: expected at least 1, got {self.threads}")
        if self.guess not in GUESS:
            raise ConfigError(f"guess: expected one of {', '.join(GUESS)}, got {self.guess!r}")

    def sampling(self) -> SamplingConfig:
        return SamplingConfig(self.temperature, 1.0, self.max_new_tokens, self.seed, detours=self.detours,
                              search_forwards=self.search_forwards, search_seconds=self.search_seconds,
                              reply_seconds=self.reply_seconds)


@dataclass
class PlanResult:
    text: str  # the raw reply, as the model wrote it
    reply: C.Reply | None  # None when it did not parse or validate
    error: str | None
    constrained: bool
    timings: dict = field(default_factory=dict)
    tokens: dict = field(default_factory=dict)
    # The finished reply of each kind with its log-probability, where both were possible.
    alternatives: list[tuple[str, float]] = field(default_factory=list)
    stopped: str = "end"  # how decoding stopped: end, length, or timeout (the reply's time budget)


@dataclass
class Planner:
    lm: LoadedModel
    template: Template
    cfg: PlannerConfig
    adapter: Adapter | None
    shots: tuple[list[dict], ...] = ()  # few-shot examples for the prompt baseline
    _prefix: PrefixCache | None = None
    guesser: Guesser | None = None  # cfg.guess's, loaded with the planner

    @classmethod
    def load(cls, template: Template, base: str | None = None, adapter: str | Path | None = "default",
             cfg: PlannerConfig | None = None, lm: LoadedModel | None = None) -> Planner:
        """`adapter`: "default" for the shipped adapter, a folder, or None for the bare base."""
        cfg = cfg or PlannerConfig()
        torch.set_num_threads(cfg.threads or usable_cores())
        lm = lm or load_model(base)
        folder = default_adapter_dir(lm.identity.get("sha256")) if adapter == "default" else adapter
        if cfg.weights == "auto":  # decided here, and kept in the config, so reports say which
            cfg = replace(cfg, weights="int4" if on_int4_grid(lm.model) else "fp32")
        applied = None
        if cfg.weights == "fp32" and folder is not None:
            applied = apply_adapter(lm, folder)
        elif cfg.weights == "int4":
            applied = read_adapter(folder, lm) if folder is not None else None
            pack_int4(lm.model, adapter_deltas(lm, applied) if applied else None)
        guesser = Guesser(template, SentenceEncoder()) if cfg.guess == "minilm" else None
        planner = cls(lm, template, cfg, applied, guesser=guesser)
        # One-time work at start-up, not inside the first query's timing: the system prompt's
        # cache, the token table, and the step graph that decoding replays (generate.py).
        planner.prefix()
        token_table(lm.tokenizer)
        capture_steps(lm.model)
        return planner

    def messages(self, inputs: C.PromptInputs) -> list[dict[str, str]]:
        msgs = C.build_messages(self.template, inputs)
        # Few-shot turns go between the system message and the query, as earlier conversation.
        return [msgs[0], *[m for shot in self.shots for m in shot[1:]], *msgs[1:]]

    def prompt_ids(self, inputs: C.PromptInputs) -> list[int]:
        text = C.render_chat(self.messages(inputs), self.lm.tokenizer.chat_template, True)
        return self.lm.tokenizer.encode(text)

    def prefix(self) -> PrefixCache:
        """The system message (and shots) are the same for every query, and so is the start of a
        first round's user turn (`<history>: none` up to `<user>:`): compute them once. A query
        reuses as much of it as its own tokens match (generate._restore_prefix)."""
        if self._prefix is None:
            a, b = (self.prompt_ids(C.PromptInputs(r, (), (), C.RobotState(self.template.home)))
                    for r in ("x", "y"))  # two requests that differ from their first token
            n = next(i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y)
            self._prefix = build_prefix_cache(self.lm.model, a[:n])
        return self._prefix

    def query(self, inputs: C.PromptInputs, constrained: bool | None = None, on_text=None) -> PlanResult:
        constrained = self.cfg.constrained if constrained is None else constrained
        t0 = time.perf_counter()
        ids = self.prompt_ids(inputs)
        rules = RoundRules.for_round(inputs, self.template, self.cfg.progress)
        vocab = rules.vocab
        cons = round_constraint(self.lm.tokenizer, rules, self.cfg.max_new_tokens) if constrained else None
        drafts = self.adapter.drafts if self.adapter and self.cfg.drafts else None
        g = generate(self.lm.model, self.lm.tokenizer, ids, self.cfg.sampling(), cons, on_text, self.prefix(), drafts)
        reply, error = None, None
        try:
            reply = C.parse_reply(g.text)
            if isinstance(reply, C.Plan):
                C.validate_plan(reply, vocab)
        except (ReplyParseError, PlanValidationError) as e:
            reply, error = None, str(e)
        if g.stopped == "timeout":  # a cut reply may parse (a plan's first actions): never run it
            reply, error = None, f"the reply did not end within its time budget ({self.cfg.reply_seconds:g} s)"
        if g.stopped == "length" and error is None and reply is None:
            error = "the reply did not end within the token budget"
        timings = {"planner_s": time.perf_counter() - t0, "prefill_s": g.prefill_s, "decode_s": g.decode_s}
        tokens = {"prompt": len(ids), "sampled": g.sampled, "forced": g.forced, "forwards": g.forwards,
                  "cached": g.cached}
        return PlanResult(g.text, reply, error, constrained, timings, tokens, g.alternatives, g.stopped)


class Queries(Protocol):
    """What `answer` needs of a planner: the `Planner`, or a stand-in that replays replies."""

    template: Template

    def query(self, inputs: C.PromptInputs, constrained: bool | None = None, on_text=None) -> PlanResult: ...


def answer(planner: Queries, inputs: C.PromptInputs, mentions=(), parts: Parts = NO_PARTS) -> PlanResult:
    """The round's reply. A task that names nothing the robot knows gets the contract's question,
    not a plan: the model, asked, would move somewhere for nothing ("bring me the unicorn":
    `go(user)`). One that names only what not to move ("don't bring me the apple") gets its own
    question. Otherwise the model's reply; where an unconstrained reply does not parse, one more
    query, constrained (a planner failure otherwise)."""
    # A guessed mention (`runtime.similarity`) answers the question of a text with none of its own.
    question = None if inputs.history or mentions else unknown_request(inputs.user, planner.template,
                                                                        inputs.state.holding)
    forbidden = [n for n, is_kind in mentions if not is_kind and n in parts.prohibited]
    if not inputs.history and forbidden and len(forbidden) == len(mentions):
        question = msg_prohibited(planner.template.lang, forbidden)
    if question:
        return PlanResult(C.REPLY_PREFIX + question, C.Message(question), None, True, {"planner_s": 0.0})
    first = planner.query(inputs)
    if first.reply is not None or first.constrained:
        return first
    result = planner.query(inputs, constrained=True)
    result.timings["planner_s"] += first.timings["planner_s"]  # the person waited for both
    return result
