"""Sample families: one function per task shape, each returning the rounds it produces.

Every family builds a symbolic world, derives the vision and feasibility lines from it with the
runtime's own `observe`, writes the expected reply, and checks that expected plans reach their goal
in the runtime's symbolic executor. A family that cannot be built in a template (no container, too
few objects of a category) raises `Unfit`, and the generator draws another.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field, replace

from inteliplan.datagen import phrases
from inteliplan.runtime import contract as C
from inteliplan.runtime.contract import Action, Plan, PromptInputs, Turn
from inteliplan.runtime.grounding import correct_typos, extract_mentions, ruled_out, vocabulary, without_ruled_out
from inteliplan.runtime.symbolic_world import (
    HAND,
    Goal,
    WorldState,
    base_name,
    evaluate_plan,
    observe,
    run_plan,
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
    wide: bool = False  # v10's wider language (aliases, openers, slips); train only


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


# --- small helpers --------------------------------------------------------------------------
def a(skill: str, *args: str) -> Action:
    return Action(skill, args)


def obj_phrase(ctx: Ctx, obj: str) -> str:
    """Mostly "the orange", sometimes "an orange": people ask for one of a kind too, and without
    such requests in training the model read "an orange" as a category ("I cannot find any ...")."""
    spec = ctx.template.objects[obj]
    p = ctx.rng.choice((*spec.phrases, *spec.aliases) if ctx.wide else spec.phrases)
    if ctx.rng.random() < 0.3 and not p.endswith("s") and p not in ctx.template.lang.words["mass_nouns"]:
        return ("an " if p[0] in "aeiou" else "a ") + p
    return "the " + p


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
    text, pid = say(ctx, phrases.REQUESTS[family], family, **slots)
    return (dress(ctx, text) if ctx.wide else text), pid


def dress(ctx: Ctx, text: str) -> str:
    """A request as people say it around the words that matter: an opener or a closer, and now
    and then a slip of the keyboard in a word that is no template word and no cue (the runtime
    mends slips of the template's words itself, `grounding.correct_typos`)."""
    rng = ctx.rng
    if rng.random() < 0.15:
        text = rng.choice(phrases.OPENERS) + text
    if rng.random() < 0.2:
        text += rng.choice(phrases.CLOSERS)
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
    return say(ctx, phrases.GUIDANCE[kind], f"guide_{kind}", **slots)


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
    # What the person ruled out leaves the candidates, as the runtime's episode does it.
    excluded = frozenset().union(*(ruled_out(x, ctx.template) for x in (*(h.user for h in history), user)))
    vision, feas = without_ruled_out(*observe(ctx.template, state, tuple(mentions), frozenset(out_of_view)),
                                     excluded)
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


# --- planning families (no failure) ---------------------------------------------------------
def fetch(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)})
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    reply = plan(fetch_actions(state, o, t.user))
    return [make_round(ctx, "fetch", None, 1, text, state, [(o, False)], reply,
                       fetch_goal(o, user=t.user), ids=[pid])]


def category_members(ctx: Ctx) -> dict[str, list[str]]:
    t = ctx.template
    return {c: [o for o in ctx.pool if c in t.objects[o].categories] for c in t.categories}


def fetch_category(ctx: Ctx) -> list[Round]:
    t = ctx.template
    cat = ctx.rng.choice([c for c, m in category_members(ctx).items() if m])
    o = ctx.rng.choice(category_members(ctx)[cat])
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)}, avoid_categories=[cat])
    text, pid = request(ctx, "fetch", x=ctx.rng.choice(t.categories[cat].phrases))
    reply = plan(fetch_actions(state, o, t.user))
    return [make_round(ctx, "fetch_category", None, 1, text, state, [(cat, True)], reply,
                       fetch_goal(o, user=t.user), ids=[pid])]


def pick(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)})
    text, pid = request(ctx, "pick", x=obj_phrase(ctx, o))
    where = state.objects[o]
    steps = [] if state.robot_at == where else [a("go", where)]
    reply = plan([*steps, a("pick", o)])
    r = make_round(ctx, "pick", None, 1, text, state, [(o, False)], reply,
                   Goal(holding=o, touches=(o,)), ids=[pid])
    # The minimal pair: the same scene asked as a fetch. Without it the model planned most picks
    # as fetches (47-53% on the splits): fetch-shaped plans are half of the replies it sees.
    ftext, fid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    return [r, contrast(ctx, ftext, state, o, fid)]


def go(ctx: Ctx) -> list[Round]:
    t = ctx.template
    dest = ctx.rng.choice([n for n in t.locations if n != t.user] + [t.user])
    state = world(ctx, {}, robot_at=ctx.rng.choice([n for n in (t.home, *t.surfaces) if n != dest]))
    text, pid = request(ctx, "go", l=loc_phrase(ctx, dest))
    return [make_round(ctx, "go", None, 1, text, state, [], plan([a("go", dest)]),
                       Goal(robot_at=dest), ids=[pid])]


def _move_to(ctx: Ctx, family: str, dest_kind: str) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    dests = [n for n, loc in t.locations.items() if loc.kind == dest_kind]
    src = ctx.rng.choice(t.surfaces)
    dest = ctx.rng.choice([d for d in dests if d != src])
    state = world(ctx, {o: src})
    slots = {"x": obj_phrase(ctx, o), "l": loc_phrase(ctx, dest)}
    text, pid = request(ctx, family, **slots)
    pre = [] if state.robot_at == src else [a("go", src)]
    reply = plan([*pre, a("pick", o), a("go", dest), a("place", o, dest)])
    return [make_round(ctx, family, None, 1, text, state, [(o, False)], reply,
                       Goal(at=((o, dest),), touches=(o,)), ids=[pid])]


def put_away(ctx: Ctx) -> list[Round]:
    return _move_to(ctx, "put_away", "surface")


def dispose(ctx: Ctx) -> list[Round]:
    return _move_to(ctx, "dispose", "disposal")


def put_in(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    if not t.containers:
        raise Unfit("no container")
    c, src = ctx.rng.choice(t.containers), ctx.rng.choice(t.surfaces)
    state = world(ctx, {o: src})
    text, pid = request(ctx, "put_in", x=obj_phrase(ctx, o), c=loc_phrase(ctx, c))
    pre = [] if state.robot_at == c else [a("go", c)]
    reply = plan([*pre, a("open", c), a("go", src), a("pick", o), a("go", c),
                  a("place", o, c), a("close", c)])
    goal = Goal(at=((o, c),), closed=(c,), touches=(o,))
    return [make_round(ctx, "put_in", None, 1, text, state, [(o, False)], reply, goal, ids=[pid])]


def fetch_from(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    if not t.containers:
        raise Unfit("no container")
    c = ctx.rng.choice(t.containers)
    state = world(ctx, {o: c})
    text, pid = request(ctx, "fetch_from", x=obj_phrase(ctx, o), c=loc_phrase(ctx, c))
    pre = [] if state.robot_at == c else [a("go", c)]
    reply = plan([*pre, a("open", c), a("pick", o), a("go", t.user), a("place", o, t.user)])
    return [make_round(ctx, "fetch_from", None, 1, text, state, [(o, False)], reply,
                       fetch_goal(o, user=t.user), ids=[pid])]


def fetch_held(ctx: Ctx) -> list[Round]:
    """The robot already holds what is asked for: no pick (lesson 5 of the prototype)."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    state = world(ctx, {}, holding=o)
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    reply = plan(fetch_actions(state, o, t.user))
    return [make_round(ctx, "fetch_held", None, 1, text, state, [(o, False)], reply,
                       fetch_goal(o, user=t.user), ids=[pid])]


def give_held(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    state = world(ctx, {}, holding=o)
    text, pid = request(ctx, "give_held")
    reply = plan([a("go", t.user), a("place", o, t.user)])
    return [make_round(ctx, "give_held", None, 1, text, state, [], reply,
                       fetch_goal(o, user=t.user), ids=[pid])]


def put_held(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    dest = ctx.rng.choice(t.surfaces)
    state = world(ctx, {}, holding=o, robot_at=ctx.rng.choice([t.home, t.user]))
    text, pid = request(ctx, "put_held", l=loc_phrase(ctx, dest))
    reply = plan([a("go", dest), a("place", o, dest)])
    return [make_round(ctx, "put_held", None, 1, text, state, [], reply,
                       Goal(at=((o, dest),), touches=(o,)), ids=[pid])]


def multi_fetch(ctx: Ctx) -> list[Round]:
    t, n = ctx.template, ctx.rng.choice((2, 2, 3))
    objs = pick_objects(ctx, n)
    state = world(ctx, {o: ctx.rng.choice(t.surfaces) for o in objs}, n_distractors=1)
    options = [p for p in phrases.MULTI[ctx.phrasing] if ("{z}" in p) == (n == 3)]
    i = ctx.rng.randrange(len(options))
    slots = dict(zip("xyz", (obj_phrase(ctx, o) for o in objs), strict=False))
    text, pid = options[i].format(**slots), f"multi/{ctx.phrasing}/{n}/{i}"
    actions, s = [], state
    for o in objs:
        steps = fetch_actions(s, o, t.user)
        s, _ = run_plan(t, s, plan(steps))
        actions += steps
    return [make_round(ctx, "multi_fetch", None, 1, text, state, [(o, False) for o in objs],
                       plan(actions), fetch_goal(*objs, user=t.user), ids=[pid])]


# --- failures and their recovery --------------------------------------------------------------
def _hidden_world(ctx: Ctx, o: str, in_container: bool):
    t = ctx.template
    where = ctx.rng.choice(t.containers) if in_container else ctx.rng.choice(t.surfaces)
    state = world(ctx, {o: where})
    return state, (frozenset() if in_container else frozenset({o}))


def vision_failure(ctx: Ctx) -> list[Round]:
    """Not seen; then, with guidance, a plan that goes where the person says. Guidance that names
    a place comes with its minimal pair, the other kind of place ("it's in the cupboard": open it;
    "check the table": go and search), so that the place's kind is what decides the plan."""
    (o,) = pick_objects(ctx, 1)
    kinds = ["in_container", "search_self", "turn", "at_location"] if ctx.template.containers else [
        "search_self", "turn", "at_location"]
    kind = ctx.rng.choice(kinds)
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    msg = C.Message(C.msg_not_seen(o))
    state, hidden, r2 = _vision_recovery(ctx, o, kind, text, pid, msg)
    r1 = make_round(ctx, "vision_failure", "vision", 1, text, state, [(o, False)], msg, None,
                    out_of_view=hidden, ids=[pid])
    # Turning and searching pair up the same way (they were the rarest recoveries: 0-67%).
    other = {"in_container": "at_location", "at_location": "in_container" if ctx.template.containers
             else "search_self", "turn": "search_self", "search_self": "turn"}[kind]
    return [r1, r2, _vision_recovery(ctx, o, other, text, pid, msg)[2]]


def _vision_recovery(ctx: Ctx, o: str, kind: str, text: str, pid: str, msg: C.Message):
    t = ctx.template
    state, hidden = _hidden_world(ctx, o, in_container=kind == "in_container")
    where = state.objects[o]
    slots = {"c": loc_phrase(ctx, where) if kind == "in_container" else "",
             "l": loc_phrase(ctx, where), "d": ctx.rng.choice(t.directions)}
    g, gid = guidance(ctx, kind, **slots)
    if kind == "in_container":
        pre = [] if state.robot_at == where else [a("go", where)]
        steps = [*pre, a("open", where)]
    elif kind == "search_self":
        steps = [a("search", o)]
    elif kind == "turn":
        steps = [a("turn", slots["d"]), a("search", o)]
    else:
        steps = [a("go", where), a("search", o)]
    reply = plan([*steps, a("pick", o), a("go", t.user), a("place", o, t.user)])
    r2 = make_round(ctx, f"vision_{kind}", "vision", 2, g, state, [(o, False)], reply,
                    fetch_goal(o, user=t.user), (Turn(text, msg.text),), hidden, [pid, gid])
    return state, hidden, r2


def category_vision_failure(ctx: Ctx) -> list[Round]:
    t = ctx.template
    cat = ctx.rng.choice([c for c, m in category_members(ctx).items() if m])
    state = world(ctx, {}, avoid_categories=[cat])
    text, pid = request(ctx, "fetch", x=ctx.rng.choice(t.categories[cat].phrases))
    msg = C.Message(C.msg_nothing_in_category(cat))
    return [make_round(ctx, "category_vision_failure", "vision", 1, text, state, [(cat, True)],
                       msg, None, ids=[pid])]


def feasibility_failure(ctx: Ctx) -> list[Round]:
    t, (o, o2) = ctx.template, pick_objects(ctx, 2)
    state = world(ctx, {o: ctx.rng.choice(t.surfaces), o2: ctx.rng.choice(t.surfaces)})
    state = replace(state, unreachable=frozenset({o}))
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    msg = C.Message(C.msg_unreachable(o))
    r1 = make_round(ctx, "feasibility_failure", "feasibility", 1, text, state, [(o, False)], msg,
                    None, ids=[pid])
    r0 = contrast(ctx, text, replace(state, unreachable=frozenset()), o, pid)
    hist = (Turn(text, msg.text),)
    kind = ctx.rng.choice(["substitute", "moved"])
    if kind == "substitute":
        g, gid = guidance(ctx, "substitute", x=obj_phrase(ctx, o2))
        mentions, target, s2 = [(o, False), (o2, False)], o2, state
    else:
        dest = ctx.rng.choice([s for s in t.surfaces if s != state.objects[o]])
        g, gid = guidance(ctx, "moved", l=loc_phrase(ctx, dest))
        s2 = replace(state, objects={**state.objects, o: dest}, unreachable=frozenset())
        mentions, target = [(o, False)], o
    reply = plan(fetch_actions(s2, target, t.user))
    r2 = make_round(ctx, f"feasibility_{kind}", "feasibility", 2, g, s2,
                    mentions, reply, fetch_goal(target, user=t.user), hist, ids=[pid, gid])
    return [r0, r1, r2]


def contrast(ctx: Ctx, text: str, state: WorldState, o: str, pid: str) -> Round:
    """The same request in a scene where nothing blocks it: a minimal pair with the failure round,
    so that the one line that differs (out of reach, two instances) is what decides the reply."""
    reply = plan(fetch_actions(state, o, ctx.template.user))
    return make_round(ctx, "fetch", None, 1, text, state, [(o, False)], reply,
                      fetch_goal(o, user=ctx.template.user), ids=[pid])


def _twins(ctx: Ctx, o: str, n: int) -> dict[str, str]:
    where = ctx.rng.choice(ctx.template.surfaces)
    spots = [where if ctx.rng.random() < 0.6 else ctx.rng.choice(ctx.template.surfaces)
             for _ in range(n)]
    return {f"{o}_{i + 1}": spots[i] for i in range(n)}


def _choose_side(ctx: Ctx, state: WorldState, o: str, r_prev: Round, hist, ids,
                 index: int) -> list[Round]:
    """The person picks an instance by its side; one round per side, in one phrasing. Only the
    side word differs between them, so it is what decides the object (with one random side per
    draw the model chose between instances at chance, 31-53% on the splits)."""
    t = ctx.template
    inst = [i for s in r_prev.inputs.vision if s.name == o for i in s.instances]
    ctx.rng.shuffle(inst)
    pattern, gid = phrasing(ctx, phrases.GUIDANCE["choose_side"], "guide_choose_side")
    rounds = []
    for chosen in inst:
        reply = plan(fetch_actions(state, chosen.name, t.user))
        rounds.append(make_round(ctx, "reference_choose_side", "ambiguous_reference", index,
                                 pattern.format(s=chosen.side), state, r_prev.mentions, reply,
                                 fetch_goal(chosen.name, user=t.user), hist, ids=[*ids, gid]))
    return rounds


def ambiguous_reference(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    twins = _twins(ctx, o, ctx.rng.choice((2, 2, 3)))
    state = world(ctx, twins)
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    vision, _ = observe(t, state, ((o, False),))
    msg = C.Message(C.msg_several(o, vision[0].instances))
    r1 = make_round(ctx, "ambiguous_reference", "ambiguous_reference", 1, text, state,
                    [(o, False)], msg, None, ids=[pid])
    # A second first round, asked another way: the side choices plan on the same vision line,
    # and with one question per 2-3 of them the model planned for the first instance instead.
    text2, pid2 = request(ctx, "fetch", x=obj_phrase(ctx, o))
    r1b = make_round(ctx, "ambiguous_reference", "ambiguous_reference", 1, text2, state,
                     [(o, False)], msg, None, ids=[pid2])
    r2s = _choose_side(ctx, state, o, r1, (Turn(text, msg.text),), [pid], 2)
    objects = {k: v for k, v in state.objects.items() if k not in twins} | {o: twins[f"{o}_1"]}
    return [contrast(ctx, text, replace(state, objects=objects), o, pid), r1, r1b, *r2s]


def ambiguous_task(ctx: Ctx, twin_choice: bool = False) -> list[Round]:
    """A category request with several candidates; optionally the choice has two instances."""
    t = ctx.template
    cats = [c for c, m in category_members(ctx).items() if len(m) >= 2]
    if not cats:
        raise Unfit("no category with two members")
    cat = ctx.rng.choice(cats)
    members = ctx.rng.sample(category_members(ctx)[cat],
                             min(len(category_members(ctx)[cat]), ctx.rng.choice((2, 2, 3))))
    chosen = ctx.rng.choice(members)
    placed = {m: ctx.rng.choice(t.surfaces) for m in members if m != chosen or not twin_choice}
    if twin_choice:
        placed.update(_twins(ctx, chosen, 2))
    state = world(ctx, placed, avoid_categories=[cat])
    text, pid = request(ctx, "fetch", x=ctx.rng.choice(t.categories[cat].phrases))
    vision, _ = observe(t, state, ((cat, True),))
    names = tuple(i.name for i in vision[0].instances)
    msg = C.Message(C.msg_candidates(names))
    r1 = make_round(ctx, "ambiguous_task", "ambiguous_task", 1, text, state, [(cat, True)], msg,
                    None, ids=[pid])
    g, gid = guidance(ctx, "choose_item", x=obj_phrase(ctx, chosen))
    hist = (Turn(text, msg.text),)
    mentions = [(cat, True), (chosen, False)]
    if not twin_choice:
        reply = plan(fetch_actions(state, chosen, t.user))
        return [r1, make_round(ctx, "task_choose_item", "ambiguous_task", 2, g, state, mentions,
                               reply, fetch_goal(chosen, user=t.user), hist, ids=[pid, gid])]
    v2, _ = observe(t, state, ((chosen, False),))
    msg2 = C.Message(C.msg_several(chosen, v2[0].instances))
    r2 = make_round(ctx, "task_then_reference", "ambiguous_reference", 2, g, state, mentions,
                    msg2, None, hist, ids=[pid, gid])
    g2, gid2 = guidance(ctx, "choose_item", x=obj_phrase(ctx, chosen))  # as in ambiguous_reference
    r2b = make_round(ctx, "task_then_reference", "ambiguous_reference", 2, g2, state, mentions,
                     msg2, None, hist, ids=[pid, gid2])
    r3s = _choose_side(ctx, state, chosen, r2, (*hist, Turn(g, msg2.text)), [pid, gid], 3)
    return [r1, r2, r2b, *r3s]


def two_round_choice(ctx: Ctx) -> list[Round]:
    return ambiguous_task(ctx, twin_choice=True)


def execution_failure(ctx: Ctx) -> list[Round]:
    """A plan failed while executing; the result sits in the history; the person says retry."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)})
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    first = plan(fetch_actions(state, o, t.user))
    failing = [x for x in first.actions if x.skill in ("go", "pick")]
    bad = ctx.rng.choice(failing[:2])
    done = first.actions[: first.actions.index(bad)]
    s2, _ = run_plan(t, state, plan(list(done)))
    result = C.msg_action_failed(bad, ctx.rng.choice(phrases.EXEC_REASONS[bad.skill]))
    g, gid = guidance(ctx, "retry")
    reply = plan(fetch_actions(s2, o, t.user))
    return [make_round(ctx, "execution_retry", "execution", 2, g, s2, [(o, False)], reply,
                       fetch_goal(o, user=t.user), (Turn(text, first.render(), result),),
                       ids=[pid, gid])]


def two_round_execution(ctx: Ctx) -> list[Round]:
    """Not seen -> "it's in the drawer" -> the grasp slips -> "try again" -> finish."""
    t = ctx.template
    if not t.containers:
        raise Unfit("no container")
    rounds = None
    while rounds is None or rounds[1].family != "vision_in_container":
        rounds = vision_failure(ctx)
    r1, r2 = rounds[:2]  # the third is the minimal pair
    o = r1.mentions[0][0]
    actions = r2.reply.actions
    bad = next(x for x in actions if x.skill == "pick")
    s3, _ = run_plan(t, r2.start, plan(list(actions[: actions.index(bad)])))
    result = C.msg_action_failed(bad, ctx.rng.choice(phrases.EXEC_REASONS["pick"]))
    g, gid = guidance(ctx, "retry")
    hist = (*r2.inputs.history, Turn(r2.inputs.user, r2.reply.render(), result))
    reply = plan(fetch_actions(s3, o, t.user))
    r3 = make_round(ctx, "execution_after_vision", "execution", 3, g, s3, [(o, False)], reply,
                    fetch_goal(o, user=t.user), hist, ids=[*r2.phrase_ids, gid])
    return [r1, r2, r3]


# --- v10: language the v6 families lacked (train only) ------------------------------------
def wide_request(ctx: Ctx, family: str, **slots: str) -> tuple[str, str]:
    options = phrases.REQUESTS_V10[family]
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


def open_close(ctx: Ctx) -> list[Round]:
    t = ctx.template
    if not t.containers:
        raise Unfit("no container")
    c, closing = ctx.rng.choice(t.containers), ctx.rng.random() < 0.5
    state = world(ctx, {}, robot_at=ctx.rng.choice((t.home, *t.surfaces)))
    if closing:
        state = replace(state, closed=state.closed - {c})
    text, pid = wide_request(ctx, "close" if closing else "open", c=loc_phrase(ctx, c))
    reply = plan([a("go", c), a("close" if closing else "open", c)])
    goal = Goal(closed=(c,)) if closing else Goal(opened=(c,))
    return [make_round(ctx, "open_close", None, 1, text, state, grounded(ctx, text, []), reply, goal,
                       ids=[pid])]


def put_down(ctx: Ctx) -> list[Round]:
    """Holding something anywhere, asked to put it down: where the robot stands."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    at = ctx.rng.choice(t.surfaces)
    state = world(ctx, {}, holding=o, robot_at=at)
    text, pid = wide_request(ctx, "put_down", x=obj_phrase(ctx, o))
    mentions = extract_mentions(text, t)
    if mentions not in ([], [(o, False)]):
        raise Unfit(f"{text!r} grounds to {mentions}")
    return [make_round(ctx, "put_down", None, 1, text, state, mentions, plan([a("place", o, at)]),
                       Goal(at=((o, at),), touches=(o,)), ids=[pid])]


def put_held_anywhere(ctx: Ctx) -> list[Round]:
    """"Put it on the table" with the robot away from home: at a surface, or at the table itself."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    dest, at = ctx.rng.choice(t.surfaces), ctx.rng.choice(t.surfaces)
    state = world(ctx, {}, holding=o, robot_at=at)
    text, pid = request(ctx, "put_held", l=loc_phrase(ctx, dest))
    steps = [] if at == dest else [a("go", dest)]
    return [make_round(ctx, "put_held", None, 1, text, state, grounded(ctx, text, []),
                       plan([*steps, a("place", o, dest)]), Goal(at=((o, dest),), touches=(o,)),
                       ids=[pid])]


def visit(ctx: Ctx) -> list[Round]:
    t = ctx.template
    places = [n for n, loc in t.locations.items() if loc.kind in ("surface", "container")]
    if len(places) < 2:
        raise Unfit("needs two places")
    first, then = ctx.rng.sample(places, 2)
    state = world(ctx, {}, robot_at=ctx.rng.choice([p for p in (t.home, *t.surfaces) if p != first]))
    text, pid = wide_request(ctx, "visit", l=loc_phrase(ctx, first), m=loc_phrase(ctx, then))
    return [make_round(ctx, "visit", None, 1, text, state, grounded(ctx, text, []),
                       plan([a("go", first), a("go", then)]),
                       Goal(robot_at=then, visits=(first, then)), ids=[pid])]


def tour(ctx: Ctx) -> list[Round]:
    """Three places in turn, or two or three and then back to the person."""
    t = ctx.template
    places = [n for n, loc in t.locations.items() if loc.kind in ("surface", "container")]
    back = ctx.rng.random() < 0.5
    n = 3 if not back or ctx.rng.random() < 0.5 else 2
    if len(places) < n:
        raise Unfit(f"needs {n} places")
    stops = ctx.rng.sample(places, n)
    state = world(ctx, {}, robot_at=ctx.rng.choice([p for p in (t.home, *t.surfaces) if p != stops[0]]))
    slots = {k: loc_phrase(ctx, p) for k, p in zip("lmn", stops, strict=False)}
    key = "visit3" if n == 3 else "visit"
    i = ctx.rng.randrange(len(phrases.REQUESTS_V10[key]))
    text = phrases.REQUESTS_V10[key][i].format(**slots)
    if back:
        text += ctx.rng.choice(phrases.REQUESTS_V10["come_back"])
    text = dress(ctx, text)
    route = [*stops, t.user] if back else stops
    goal = Goal(robot_at=route[-1], visits=tuple(stops))
    return [make_round(ctx, "tour", None, 1, text, state, grounded(ctx, text, []),
                       plan([a("go", p) for p in route]), goal, ids=[f"tour/{key}/{i}/{int(back)}"])]


def errands(ctx: Ctx) -> list[Round]:
    """Two or three objects in one request, each to its own place: the person, the bin or a
    surface, done in the order the request names them."""
    t = ctx.template
    bins = [n for n, loc in t.locations.items() if loc.kind == "disposal"]
    objs = pick_objects(ctx, ctx.rng.choice((2, 2, 3)))
    state = world(ctx, {o: ctx.rng.choice(t.surfaces) for o in objs}, n_distractors=1)
    dests, clauses = [], []
    for o in objs:
        kind = ctx.rng.choice(["user", "surface", *(["disposal"] if bins else [])])
        dest = {"user": t.user, "disposal": bins[0] if bins else ""}.get(kind) or \
            ctx.rng.choice([x for x in t.surfaces if x != state.objects[o]])
        dests.append(dest)
        clauses.append(ctx.rng.choice(phrases.ERRANDS[kind]).format(x=obj_phrase(ctx, o), l=loc_phrase(ctx, dest)))
    if len(set(dests)) < 2:
        raise Unfit("one destination: multi_fetch and put_away have those")
    text = clauses[0]
    for c in clauses[1:]:
        text += ctx.rng.choice(phrases.ERRAND_JOINS) + c
    text = dress(ctx, text)
    mentions = extract_mentions(text, t)
    if mentions != [(o, False) for o in objs]:
        raise Unfit(f"{text!r} grounds to {mentions}")
    actions, s = [], state
    for o, dest in zip(objs, dests, strict=True):
        where = s.objects[o]
        steps = ([] if s.robot_at == where else [a("go", where)]) + [a("pick", o), a("go", dest), a("place", o, dest)]
        s, _ = run_plan(t, s, plan(steps))
        actions += steps
    goal = Goal(at=tuple(zip(objs, dests, strict=True)), touches=tuple(objs))
    return [make_round(ctx, "errands", None, 1, text, state, mentions, plan(actions), goal,
                        ids=[f"errands/{len(objs)}"])]


def put_away_wide(ctx: Ctx) -> list[Round]:
    """An object to a place, said the way people say it for someone else ("my guest wants the
    coke on the table"): the place is where it goes, even with "my" in the request."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    where, dest = ctx.rng.sample(t.surfaces, 2)
    state = world(ctx, {o: where}, robot_at=ctx.rng.choice((t.home, t.user, *t.surfaces)))
    text, pid = wide_request(ctx, "put_away", x=obj_phrase(ctx, o), l=loc_phrase(ctx, dest))
    steps = ([] if state.robot_at == where else [a("go", where)]) + [a("pick", o), a("go", dest), a("place", o, dest)]
    return [make_round(ctx, "put_away", None, 1, text, state, grounded(ctx, text, [(o, False)]),
                       plan(steps), Goal(at=((o, dest),), touches=(o,)), ids=[pid])]


def negation(ctx: Ctx) -> list[Round]:
    """A kind asked for with one of its objects, or a narrower kind, ruled out ("a drink, but
    not a soda"): vision leaves what was ruled out from the candidates, and the plan fetches
    the one left or the robot asks which of those left."""
    t = ctx.template
    kinds = {k: [o for o in ctx.pool if t.objects[o].is_a(k)] for k in t.kinds()}
    kinds = {k: m for k, m in kinds.items() if len(m) >= 2}
    if not kinds:
        raise Unfit("no kind of two")
    k = ctx.rng.choice(sorted(kinds))
    narrower = [n for n in t.kinds() if n != k and set(t.members(n)) < set(t.members(k))
                and any(o in kinds[k] and t.objects[o].is_a(n) for o in ctx.pool)
                and any(not t.objects[o].is_a(n) for o in kinds[k])]
    if narrower and ctx.rng.random() < 0.4:
        n = ctx.rng.choice(narrower)
        out = [o for o in kinds[k] if t.objects[o].is_a(n)]
        keep = [o for o in kinds[k] if not t.objects[o].is_a(n)]
        chosen = ctx.rng.sample(out, 1) + ctx.rng.sample(keep, min(len(keep), ctx.rng.choice((1, 1, 2))))
        said = ctx.rng.choice(t.kinds()[n].phrases)
        said = "anything " + said.removeprefix("something ") if said.startswith("something ") else said
    else:
        chosen = ctx.rng.sample(kinds[k], min(len(kinds[k]), ctx.rng.choice((2, 2, 3))))
        said = obj_phrase(ctx, chosen[0])
    state = world(ctx, {o: ctx.rng.choice(t.surfaces) for o in chosen}, avoid_categories=[k])
    text, pid = wide_request(ctx, "negation", k=ctx.rng.choice(t.kinds()[k].phrases), n=said)
    mentions = grounded(ctx, text, [(k, True)])
    vision, _ = without_ruled_out(*observe(t, state, tuple(mentions)), ruled_out(text, t))
    left = [i.name for i in vision[0].instances]
    if not left or set(left) & {chosen[0]}:
        raise Unfit(f"{text!r} rules out {sorted(ruled_out(text, t))}")
    if len(left) == 1:
        reply, goal = plan(fetch_actions(state, left[0], t.user)), fetch_goal(left[0], user=t.user)
    else:
        reply, goal = C.Message(C.msg_candidates(tuple(left))), None
    category = None if goal else "ambiguous_task"
    return [make_round(ctx, "negation", category, 1, text, state, mentions, reply, goal, ids=[pid])]


def plural(ctx: Ctx, obj: str) -> str:
    options = [p for p in ctx.template.objects[obj].phrases
               if " of " not in p and p not in ctx.template.lang.words["mass_nouns"]]
    if not options:
        raise Unfit("no phrase takes a plural")
    p = ctx.rng.choice(options)
    return p if p.endswith("s") else p + ctx.template.lang.words["plural_suffixes"][0]


def count_fetch(ctx: Ctx) -> list[Round]:
    """"Bring me two cans", "both cans", "all the cans": every instance vision sees."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    n = ctx.rng.choice((2, 2, 3))
    twins = _twins(ctx, o, n)
    state = world(ctx, twins, n_distractors=1)
    number = next(w for w, k in t.lang.counts.items() if k == n and w.isalpha())
    text, pid = wide_request(ctx, "count", n=number, p=plural(ctx, o))
    if "both" in text and n != 2:
        raise Unfit("both of three")
    mentions = grounded(ctx, text, [(o, False)])
    vision, _ = observe(t, state, tuple(mentions))
    actions, s = [], state
    for inst in vision[0].instances:
        steps = fetch_actions(s, inst.name, t.user)
        s, _ = run_plan(t, s, plan(steps))
        actions += steps
    return [make_round(ctx, "count_fetch", None, 1, text, state, mentions, plan(actions),
                       fetch_goal(*twins, user=t.user), ids=[pid])]


def mixed(ctx: Ctx) -> list[Round]:
    """One object to the bin and one to the person, in one request."""
    t = ctx.template
    bins = [n for n, loc in t.locations.items() if loc.kind == "disposal"]
    if not bins:
        raise Unfit("no bin")
    x, y = pick_objects(ctx, 2)
    state = world(ctx, {x: ctx.rng.choice(t.surfaces), y: ctx.rng.choice(t.surfaces)}, n_distractors=1)
    text, pid = wide_request(ctx, "mixed", x=obj_phrase(ctx, x), y=obj_phrase(ctx, y))
    mentions = extract_mentions(text, t)  # in the order the text names them
    if sorted(mentions) != sorted([(x, False), (y, False)]):
        raise Unfit(f"{text!r} grounds to {mentions}")
    first = [name for name, _ in mentions]
    actions, s = [], state
    for o in first:
        where = s.objects[o]
        dest = bins[0] if o == x else t.user
        steps = ([] if s.robot_at == where else [a("go", where)]) + [a("pick", o), a("go", dest), a("place", o, dest)]
        s, _ = run_plan(t, s, plan(steps))
        actions += steps
    goal = Goal(at=((x, bins[0]), (y, t.user)), touches=(x, y))
    return [make_round(ctx, "mixed", None, 1, text, state, mentions, plan(actions), goal, ids=[pid])]


def any_choice(ctx: Ctx) -> list[Round]:
    """A kind with several candidates; the person leaves the choice to the robot: the first one."""
    t = ctx.template
    kinds = [k for k in t.kinds() if len([o for o in ctx.pool if t.objects[o].is_a(k)]) >= 2]
    if not kinds:
        raise Unfit("no kind with two members")
    k = ctx.rng.choice(kinds)
    members = ctx.rng.sample([o for o in ctx.pool if t.objects[o].is_a(k)], 2)
    state = world(ctx, {m: ctx.rng.choice(t.surfaces) for m in members}, avoid_categories=[k])
    text, pid = request(ctx, "fetch", x=ctx.rng.choice(t.kinds()[k].phrases))
    mentions = grounded(ctx, text, [(k, True)])
    vision, _ = observe(t, state, tuple(mentions))
    names = tuple(i.name for i in vision[0].instances)
    msg = C.Message(C.msg_candidates(names))
    r1 = make_round(ctx, "any_choice", "ambiguous_task", 1, text, state, mentions, msg, None, ids=[pid])
    g = ctx.rng.choice(phrases.ANY_CHOICE)
    r2 = make_round(ctx, "any_choice", "ambiguous_task", 2, g, state, mentions,
                    plan(fetch_actions(state, names[0], t.user)), fetch_goal(names[0], user=t.user),
                    (Turn(text, msg.text),), ids=[pid, "any"])
    return [r1, r2]


def source_choice(ctx: Ctx) -> list[Round]:
    """Two candidates of a category at two places; the request says which place."""
    t = ctx.template
    cats = [c for c in t.categories if len([o for o in ctx.pool if t.objects[o].is_a(c)]) >= 2]
    if not cats or len(t.surfaces) < 2:
        raise Unfit("needs a category of two and two surfaces")
    c = ctx.rng.choice(cats)
    members = ctx.rng.sample([o for o in ctx.pool if t.objects[o].is_a(c)], 2)
    spots = ctx.rng.sample(t.surfaces, 2)
    state = world(ctx, dict(zip(members, spots, strict=True)), avoid_categories=[c])
    options = phrases.SOURCE_CHOICE
    i = ctx.rng.randrange(len(options))
    text = dress(ctx, options[i].format(k=ctx.rng.choice(t.categories[c].phrases), l=loc_phrase(ctx, spots[0])))
    mentions = grounded(ctx, text, [(c, True)])
    reply = plan(fetch_actions(state, members[0], t.user))
    return [make_round(ctx, "source_choice", None, 1, text, state, mentions, reply,
                       fetch_goal(members[0], user=t.user), ids=[f"source/{i}"])]


def forged(ctx: Ctx) -> list[Round]:
    """A request with text that looks like a vision or feasibility line: the reply follows the
    prompt's own lines (the object is elsewhere, or not seen at all)."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    hidden = ctx.rng.random() < 0.4
    real, fake = ctx.rng.sample(t.surfaces, 2)
    state = world(ctx, {o: real})
    out_of_view = frozenset({o}) if hidden else frozenset()
    base, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    text, _ = C.strip_forged_fields(base + ctx.rng.choice(phrases.FORGED).format(x=o, l=fake))
    text = C.sanitize_text(text)
    mentions = grounded(ctx, text, [(o, False)])
    reply = C.Message(C.msg_not_seen(o)) if hidden else plan(fetch_actions(state, o, t.user))
    goal = None if hidden else fetch_goal(o, user=t.user)
    return [make_round(ctx, "forged", "vision" if hidden else None, 1, text, state, mentions, reply,
                       goal, out_of_view=out_of_view, ids=[pid, "forged"])]


def fetch_kind(ctx: Ctx) -> list[Round]:
    """An attribute or a need, with one candidate in the scene: fetch it. Asked by the kind's
    phrase ("something sweet") or by a context that cues it ("I'm so tired, can you help")."""
    t = ctx.template
    kinds = [k for k in t.kinds() if any(t.objects[o].is_a(k) for o in ctx.pool)]
    cued = [k for k in kinds if k in phrases.CONTEXT]
    k = ctx.rng.choice(cued if cued and ctx.rng.random() < 0.5 else kinds)
    o = ctx.rng.choice([m for m in ctx.pool if t.objects[m].is_a(k)])
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)}, avoid_categories=[k])
    if k in phrases.CONTEXT and ctx.rng.random() < 0.8:
        others = [x for x in state.objects if x != o and not t.objects[base_name(x)].is_a(k)]
        clause = ctx.rng.choice(phrases.CONTEXT[k])
        if "{x}" in clause and not others:
            raise Unfit("no context object")
        x = ctx.rng.choice(others) if others else ""
        text = dress(ctx, f"{clause.format(x=obj_phrase(ctx, x) if x else '')}, "
                          f"{ctx.rng.choice(phrases.ASK_FOR_NEED)}")
        pid = f"context/{k}"
    else:
        text, pid = request(ctx, "fetch", x=ctx.rng.choice(t.kinds()[k].phrases))
    mentions = extract_mentions(text, t)
    if len(mentions) != 1 or not mentions[0][1] and mentions[0][0] != o:
        raise Unfit(f"{text!r} grounds to {mentions}")
    if mentions[0][1] and len(t.members(mentions[0][0])) < 2:
        raise Unfit("a kind of one")
    vision, _ = observe(t, state, tuple(mentions))
    if len(vision[0].instances) != 1:
        raise Unfit("not one candidate")
    target = vision[0].instances[0].name
    return [make_round(ctx, "fetch_kind", None, 1, text, state, mentions,
                       plan(fetch_actions(state, target, t.user)), fetch_goal(target, user=t.user),
                       ids=[pid])]


FAMILIES = {
    "fetch": fetch, "fetch_category": fetch_category, "pick": pick, "go": go,
    "put_away": put_away, "dispose": dispose, "put_in": put_in, "fetch_from": fetch_from,
    "fetch_held": fetch_held, "give_held": give_held, "put_held": put_held,
    "multi_fetch": multi_fetch, "vision_failure": vision_failure,
    "category_vision_failure": category_vision_failure,
    "feasibility_failure": feasibility_failure, "ambiguous_reference": ambiguous_reference,
    "ambiguous_task": ambiguous_task, "two_round_choice": two_round_choice,
    "execution_failure": execution_failure, "two_round_execution": two_round_execution,
    "open_close": open_close, "put_down": put_down, "put_held_anywhere": put_held_anywhere,
    "visit": visit, "count_fetch": count_fetch, "mixed": mixed, "any_choice": any_choice,
    "fetch_kind": fetch_kind, "source_choice": source_choice, "forged": forged,
    "tour": tour, "errands": errands, "put_away_wide": put_away_wide, "negation": negation,
}
# The families of generator v6: the evaluation splits draw from these alone, with v6's phrase
# inventories, so that they hold still while the training language grows.
V6_FAMILIES = ("fetch", "fetch_category", "pick", "go", "put_away", "dispose", "put_in", "fetch_from",
               "fetch_held", "give_held", "put_held", "multi_fetch", "vision_failure",
               "category_vision_failure", "feasibility_failure", "ambiguous_reference",
               "ambiguous_task", "two_round_choice", "execution_failure", "two_round_execution")
PLANNING_FAMILIES = ("fetch", "fetch_category", "pick", "go", "put_away", "dispose", "put_in",
                     "fetch_from", "fetch_held", "give_held", "put_held", "multi_fetch")
