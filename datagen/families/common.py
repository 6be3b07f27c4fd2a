"""What every family builds with: the draw's context, a round, the phrasing, the
symbolic world and the expected plans and goals."""

from __future__ import annotations

import random
from dataclasses import dataclass, field

from inteliplan.datagen.phrases import Phrases, load_phrases
from inteliplan.runtime import contract as C
from inteliplan.runtime.contract import Action, Plan, PromptInputs, Turn
from inteliplan.runtime.grounding import (
    as_asked,
    correct_typos,
    extract_mentions,
    ruled_out,
    vocabulary,
)
from inteliplan.runtime.symbolic_world import (
    HAND,
    Goal,
    WorldState,
    base_name,
    evaluate_plan,
    observe,
)
from inteliplan.runtime.template import Template


class Unfit(Exception):
    """This family cannot be drawn in this template or pool; draw another."""


@dataclass
class Ctx:
    template: Template
    rng: random.Random
    pool: tuple[str, ...]  # target objects (seen or unseen)
    phrasing: str  # "seen" | "unseen"
    distractor_pool: tuple[str, ...] = ()
    wide: bool = False  # the wider language (aliases, openers, slips); train only
    held: HeldOut = field(default_factory=lambda: HeldOut())  # words kept out of training
    unseen_words: bool = False  # draw the held-out words where a thing has some (their split)

    @property
    def phrases(self) -> Phrases:
        return load_phrases(self.template.lang.code)


@dataclass(frozen=True)
class HeldOut:
    """Words of the template that train.jsonl never holds: whole aliases of objects and whole
    phrases of kinds and attributes, as (name, phrase) pairs. Only the `unseen_words` split says
    them, so that it measures how the planner takes words it was not trained on, which the
    runtime still reads through the template."""

    aliases: frozenset[tuple[str, str]] = frozenset()
    kind_phrases: frozenset[tuple[str, str]] = frozenset()

    def to_dict(self) -> dict[str, dict[str, list[str]]]:
        def group(pairs: frozenset[tuple[str, str]]) -> dict[str, list[str]]:
            out: dict[str, list[str]] = {}
            for name, phrase in sorted(pairs):
                out.setdefault(name, []).append(phrase)
            return out
        return {"aliases": group(self.aliases), "kind_phrases": group(self.kind_phrases)}

    def words(self) -> tuple[str, ...]:
        return tuple(sorted({p for _, p in self.aliases | self.kind_phrases}))


@dataclass
class Round:
    """One planner call: its inputs, the expected reply, and what scoring needs."""

    family: str
    category: str | None
    index: int
    inputs: PromptInputs
    reply: C.Reply
    start: WorldState
    goal: Goal | None
    out_of_view: frozenset[str]
    mentions: tuple[tuple[str, bool], ...]
    phrase_ids: tuple[str, ...] = field(default=())


def a(skill: str, *args: str) -> Action:
    return Action(skill, args)


def obj_phrase(ctx: Ctx, obj: str) -> str:
    """Mostly "the orange", sometimes "an orange": people ask for one of a kind too, and without
    such requests in training the model read "an orange" as a category ("I cannot find any ...")."""
    spec = ctx.template.objects[obj]
    held = [p for p in spec.aliases if (obj, p) in ctx.held.aliases]
    if ctx.unseen_words and held:
        options = held
    else:
        options = [p for p in ((*spec.phrases, *spec.aliases) if ctx.wide else spec.phrases) if p not in held]
    p = ctx.rng.choice(options)
    if ctx.rng.random() < 0.3 and not p.endswith("s") and p not in ctx.template.lang.words["mass_nouns"]:
        return ctx.phrases.indefinite(p)
    return ctx.phrases.definite(p)


def kind_phrase(ctx: Ctx, kind: str) -> str:
    """One phrase of a category or attribute ("a drink", "something sweet"): a held-out one in
    the `unseen_words` split where the kind has one, else one of those training may say."""
    phrases = ctx.template.kinds()[kind].phrases
    held = [p for p in phrases if (kind, p) in ctx.held.kind_phrases]
    if ctx.unseen_words and held:
        return ctx.rng.choice(held)
    return ctx.rng.choice([p for p in phrases if p not in held])


def loc_phrase(ctx: Ctx, loc: str) -> str:
    return ctx.rng.choice(ctx.template.locations[loc].phrases)


def phrasing(ctx: Ctx, table: dict[str, tuple[str, ...]], family: str) -> tuple[str, str]:
    """One pattern of this context's phrasing (seen or unseen), unfilled, and its phrase id."""
    options = table[ctx.phrasing]
    i = ctx.rng.randrange(len(options))
    return options[i], f"{family}/{ctx.phrasing}/{i}"


def say(ctx: Ctx, table: dict[str, tuple[str, ...]], family: str, **slots: str) -> tuple[str, str]:
    pattern, pid = phrasing(ctx, table, family)
    return pattern.format(**slots), pid


def request(ctx: Ctx, family: str, **slots: str) -> tuple[str, str]:
    text, pid = say(ctx, ctx.phrases.requests[family], family, **slots)
    return (dress(ctx, text) if ctx.wide else text), pid


def dress(ctx: Ctx, text: str) -> str:
    """A request as people say it around the words that matter: an opener or a closer, and now
    and then a slip of the keyboard in a word that is no template word and no cue (the runtime
    mends slips of the template's words itself, `grounding.correct_typos`)."""
    rng = ctx.rng
    if rng.random() < 0.15:
        text = rng.choice(ctx.phrases.openers) + text
    if rng.random() < 0.2:
        text += rng.choice(ctx.phrases.closers)
    if rng.random() < 0.1:
        text = slip(ctx, text)
    return correct_typos(text, ctx.template)[0]


def slip(ctx: Ctx, text: str) -> str:
    words = text.split(" ")
    cues = {w.rstrip("*") for key in ("delivery", "disposal", "sides", "stop", "any_choice", "all_of")
            for w in ctx.template.lang.words[key]} | set(ctx.template.lang.counts)
    options = [i for i, w in enumerate(words) if len(w) >= 5 and w.isalpha()
               and w.lower() not in vocabulary(ctx.template) and not any(w.lower().startswith(c) for c in cues)]
    if not options:
        return text
    i = ctx.rng.choice(options)
    w, j = words[i], ctx.rng.randrange(1, len(words[i]) - 1)
    words[i] = w[:j] + w[j + 1] + w[j] + w[j + 2:]  # two letters swapped
    return " ".join(words)


def guidance(ctx: Ctx, kind: str, **slots: str) -> tuple[str, str]:
    return say(ctx, ctx.phrases.guidance[kind], f"guide_{kind}", **slots)


def pick_objects(ctx: Ctx, n: int, exclude: tuple[str, ...] = ()) -> list[str]:
    pool = [o for o in ctx.pool if o not in exclude]
    if len(pool) < n:
        raise Unfit(f"needs {n} objects")
    return ctx.rng.sample(pool, n)


def world(ctx: Ctx, placed: dict[str, str], robot_at: str | None = None,
          holding: str | None = None, n_distractors: int = 2, avoid_categories=()) -> WorldState:
    """A scene with the given objects placed, some distractors, and all containers closed."""
    t, rng = ctx.template, ctx.rng
    objects = dict(placed)
    bases = {base_name(o) for o in objects}
    pool = [o for o in (ctx.distractor_pool or ctx.pool) if o not in bases and o != holding
            and not any(t.objects[o].is_a(c) for c in avoid_categories)]
    for o in rng.sample(pool, min(n_distractors, len(pool))):
        objects[o] = rng.choice(t.surfaces)
    if holding:
        objects[holding] = HAND
    start = robot_at or rng.choice((t.home, *t.surfaces))
    return WorldState(start, holding, objects, frozenset(t.containers))


def fetch_actions(state: WorldState, obj: str, user: str) -> list[Action]:
    if state.holding == obj:
        return [a("go", user), a("place", obj, user)]
    where = state.objects[obj]
    steps = [] if state.robot_at == where else [a("go", where)]
    return [*steps, a("pick", obj), a("go", user), a("place", obj, user)]


def make_round(ctx: Ctx, family: str, category: str | None, index: int, user: str,
               state: WorldState, mentions, reply: C.Reply, goal: Goal | None,
               history: tuple[Turn, ...] = (), out_of_view=frozenset(), ids=()) -> Round:
    # What the person ruled out leaves the candidates, and the rest as the runtime's episode does it.
    excluded = frozenset().union(*(ruled_out(x, ctx.template) for x in (*(h.user for h in history), user)))
    vision, feas = as_asked(*observe(ctx.template, state, tuple(mentions), frozenset(out_of_view)), excluded,
                            history[0].user if history else user, user, tuple(history), ctx.template)
    opened = tuple(c for c in ctx.template.containers if c not in state.closed)
    inputs = PromptInputs(user, vision, feas, C.RobotState(state.robot_at, state.holding, opened), history)
    if isinstance(reply, Plan) and goal is not None:
        outcome = evaluate_plan(ctx.template, state, reply, goal)
        if not outcome.ok:
            raise AssertionError(f"{family}: expected plan fails its goal: {outcome.reason}")
    return Round(family, category, index, inputs, reply, state, goal, frozenset(out_of_view),
                 tuple(mentions), tuple(ids))


def fetch_goal(*objs: str, user: str) -> Goal:
    return Goal(at=tuple((o, user) for o in objs), touches=tuple(objs))


def plan(actions: list[Action]) -> Plan:
    return Plan(tuple(actions))


def category_members(ctx: Ctx) -> dict[str, list[str]]:
    t = ctx.template
    return {c: [o for o in ctx.pool if c in t.objects[o].categories] for c in t.categories}


def contrast(ctx: Ctx, text: str, state: WorldState, o: str, pid: str) -> Round:
    """The same request in a scene where nothing blocks it: a minimal pair with the failure round,
    so that the one line that differs (out of reach, two instances) is what decides the reply."""
    reply = plan(fetch_actions(state, o, ctx.template.user))
    return make_round(ctx, "fetch", None, 1, text, state, [(o, False)], reply,
                      fetch_goal(o, user=ctx.template.user), ids=[pid])


def twin_places(ctx: Ctx, o: str, n: int) -> dict[str, str]:
    where = ctx.rng.choice(ctx.template.surfaces)
    spots = [where if ctx.rng.random() < 0.6 else ctx.rng.choice(ctx.template.surfaces)
             for _ in range(n)]
    return {f"{o}_{i + 1}": spots[i] for i in range(n)}


# The wider language of the training set (WIDE_REQUESTS; the splits never draw it).
def wide_request(ctx: Ctx, family: str, **slots: str) -> tuple[str, str]:
    options = ctx.phrases.wide_requests[family]
    i = ctx.rng.randrange(len(options))
    return dress(ctx, options[i].format(**slots)), f"{family}/v10/{i}"


def grounded(ctx: Ctx, text: str, expected: list[tuple[str, bool]]) -> list[tuple[str, bool]]:
    """The mentions the runtime reads off `text`, which must be what the family meant: the
    training prompt then shows what a real request's prompt would (a dressed word that grounds
    to something else makes the draw unfit)."""
    found = extract_mentions(text, ctx.template)
    if found != expected:
        raise Unfit(f"{text!r} grounds to {found}, not {expected}")
    return found


def plural(ctx: Ctx, obj: str) -> str:
    options = [p for p in ctx.template.objects[obj].phrases
               if not set(p.split()) & set(ctx.template.lang.words["of_words"])
               and p not in ctx.template.lang.words["mass_nouns"]]
    if not options:
        raise Unfit("no phrase takes a plural")
    p = ctx.rng.choice(options)
    return p if p.endswith("s") else p + ctx.template.lang.words["plural_suffixes"][0]
