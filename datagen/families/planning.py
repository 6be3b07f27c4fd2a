"""Requests that go straight to a plan: fetch, put, dispose, open and close, visit, errands."""

from __future__ import annotations

from dataclasses import replace

from inteliplan.datagen.families.common import (
    Ctx,
    Round,
    Unfit,
    a,
    category_members,
    contrast,
    dress,
    fetch_actions,
    fetch_goal,
    grounded,
    kind_phrase,
    loc_phrase,
    make_round,
    obj_phrase,
    pick_objects,
    plan,
    request,
    wide_request,
    world,
)
from inteliplan.runtime.grounding import extract_mentions
from inteliplan.runtime.symbolic_world import (
    Goal,
    base_name,
    observe,
    run_plan,
)


def fetch(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)})
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    reply = plan(fetch_actions(state, o, t.user))
    return [make_round(ctx, "fetch", None, 1, text, state, [(o, False)], reply,
                       fetch_goal(o, user=t.user), ids=[pid])]


def fetch_category(ctx: Ctx) -> list[Round]:
    t = ctx.template
    cat = ctx.rng.choice([c for c, m in category_members(ctx).items() if m])
    o = ctx.rng.choice(category_members(ctx)[cat])
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)}, avoid_categories=[cat])
    text, pid = request(ctx, "fetch", x=kind_phrase(ctx, cat))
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
    """The robot already holds what is asked for: no pick."""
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
    options = [p for p in ctx.phrases.multi[ctx.phrasing] if ("{z}" in p) == (n == 3)]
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
    i = ctx.rng.randrange(len(ctx.phrases.wide_requests[key]))
    text = ctx.phrases.wide_requests[key][i].format(**slots)
    if back:
        text += ctx.rng.choice(ctx.phrases.wide_requests["come_back"])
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
        clauses.append(ctx.rng.choice(ctx.phrases.errands[kind]).format(x=obj_phrase(ctx, o), l=loc_phrase(ctx, dest)))
    if len(set(dests)) < 2:
        raise Unfit("one destination: multi_fetch and put_away have those")
    text = clauses[0]
    for c in clauses[1:]:
        text += ctx.rng.choice(ctx.phrases.errand_joins) + c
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


def fetch_kind(ctx: Ctx) -> list[Round]:
    """An attribute or a need, with one candidate in the scene: fetch it. Asked by the kind's
    phrase ("something sweet") or by a context that cues it ("I'm so tired, can you help")."""
    t = ctx.template
    kinds = [k for k in t.kinds() if any(t.objects[o].is_a(k) for o in ctx.pool)]
    cued = [k for k in kinds if k in ctx.phrases.context]
    k = ctx.rng.choice(cued if cued and ctx.rng.random() < 0.5 else kinds)
    o = ctx.rng.choice([m for m in ctx.pool if t.objects[m].is_a(k)])
    state = world(ctx, {o: ctx.rng.choice(t.surfaces)}, avoid_categories=[k])
    if k in ctx.phrases.context and ctx.rng.random() < 0.8:
        others = [x for x in state.objects if x != o and not t.objects[base_name(x)].is_a(k)]
        clause = ctx.rng.choice(ctx.phrases.context[k])
        if "{x}" in clause and not others:
            raise Unfit("no context object")
        x = ctx.rng.choice(others) if others else ""
        text = dress(ctx, f"{clause.format(x=obj_phrase(ctx, x) if x else '')}, "
                          f"{ctx.rng.choice(ctx.phrases.ask_for_need)}")
        pid = f"context/{k}"
    else:
        text, pid = request(ctx, "fetch", x=kind_phrase(ctx, k))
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
