"""Failures and their recovery: what vision does not see, what the arm cannot reach, an
action that fails, and the person's guidance after."""

from __future__ import annotations

from dataclasses import replace

from inteliplan.datagen.families.common import (
    Ctx,
    Round,
    Unfit,
    a,
    category_members,
    contrast,
    fetch_actions,
    fetch_goal,
    guidance,
    kind_phrase,
    loc_phrase,
    make_round,
    obj_phrase,
    pick_objects,
    plan,
    request,
    world,
)
from inteliplan.runtime import contract as C
from inteliplan.runtime.contract import Turn
from inteliplan.runtime.symbolic_world import (
    run_plan,
)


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
    msg = C.Message(C.msg_not_seen(ctx.template.lang, o))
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
    cat = ctx.rng.choice([c for c, m in category_members(ctx).items() if m])
    state = world(ctx, {}, avoid_categories=[cat])
    text, pid = request(ctx, "fetch", x=kind_phrase(ctx, cat))
    msg = C.Message(C.msg_nothing_in_category(ctx.template.lang, cat))
    return [make_round(ctx, "category_vision_failure", "vision", 1, text, state, [(cat, True)],
                       msg, None, ids=[pid])]


def feasibility_failure(ctx: Ctx) -> list[Round]:
    t, (o, o2) = ctx.template, pick_objects(ctx, 2)
    state = world(ctx, {o: ctx.rng.choice(t.surfaces), o2: ctx.rng.choice(t.surfaces)})
    state = replace(state, unreachable=frozenset({o}))
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    msg = C.Message(C.msg_unreachable(ctx.template.lang, o))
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
    result = C.msg_action_failed(ctx.template.lang, bad, ctx.rng.choice(ctx.phrases.exec_reasons[bad.skill]))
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
    result = C.msg_action_failed(ctx.template.lang, bad, ctx.rng.choice(ctx.phrases.exec_reasons["pick"]))
    g, gid = guidance(ctx, "retry")
    hist = (*r2.inputs.history, Turn(r2.inputs.user, r2.reply.render(), result))
    reply = plan(fetch_actions(s3, o, t.user))
    r3 = make_round(ctx, "execution_after_vision", "execution", 3, g, s3, [(o, False)], reply,
                    fetch_goal(o, user=t.user), hist, ids=[*r2.phrase_ids, gid])
    return [r1, r2, r3]
