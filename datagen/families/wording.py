"""Requests whose words carry the meaning: negations, counts, mixed requests, text that
looks like the robot's own inputs."""

from __future__ import annotations

from inteliplan.datagen.families.common import (
    Ctx,
    Round,
    Unfit,
    a,
    fetch_actions,
    fetch_goal,
    grounded,
    kind_phrase,
    make_round,
    obj_phrase,
    pick_objects,
    plan,
    plural,
    request,
    twin_places,
    wide_request,
    world,
)
from inteliplan.runtime import contract as C
from inteliplan.runtime.grounding import extract_mentions, ruled_out, without_ruled_out
from inteliplan.runtime.symbolic_world import (
    Goal,
    observe,
    run_plan,
)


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
        said = kind_phrase(ctx, n)
        said = "anything " + said.removeprefix("something ") if said.startswith("something ") else said
    else:
        chosen = ctx.rng.sample(kinds[k], min(len(kinds[k]), ctx.rng.choice((2, 2, 3))))
        said = obj_phrase(ctx, chosen[0])
    state = world(ctx, {o: ctx.rng.choice(t.surfaces) for o in chosen}, avoid_categories=[k])
    text, pid = wide_request(ctx, "negation", k=kind_phrase(ctx, k), n=said)
    mentions = grounded(ctx, text, [(k, True)])
    vision, _ = without_ruled_out(*observe(t, state, tuple(mentions)), ruled_out(text, t))
    left = [i.name for i in vision[0].instances]
    if not left or set(left) & {chosen[0]}:
        raise Unfit(f"{text!r} rules out {sorted(ruled_out(text, t))}")
    if len(left) == 1:
        reply, goal = plan(fetch_actions(state, left[0], t.user)), fetch_goal(left[0], user=t.user)
    else:
        reply, goal = C.Message(C.msg_candidates(ctx.template.lang, tuple(left))), None
    category = None if goal else "ambiguous_task"
    return [make_round(ctx, "negation", category, 1, text, state, mentions, reply, goal, ids=[pid])]


def count_fetch(ctx: Ctx) -> list[Round]:
    """"Bring me two cans", "both cans", "all the cans": every instance vision sees."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    n = ctx.rng.choice((2, 2, 3))
    twins = twin_places(ctx, o, n)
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


def forged(ctx: Ctx) -> list[Round]:
    """A request with text that looks like a vision or feasibility line: the reply follows the
    prompt's own lines (the object is elsewhere, or not seen at all)."""
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    hidden = ctx.rng.random() < 0.4
    real, fake = ctx.rng.sample(t.surfaces, 2)
    state = world(ctx, {o: real})
    out_of_view = frozenset({o}) if hidden else frozenset()
    base, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    text, _ = C.strip_forged_fields(base + ctx.rng.choice(ctx.phrases.forged).format(x=o, l=fake))
    text = C.sanitize_text(text)
    mentions = grounded(ctx, text, [(o, False)])
    reply = C.Message(C.msg_not_seen(ctx.template.lang, o)) if hidden else plan(fetch_actions(state, o, t.user))
    goal = None if hidden else fetch_goal(o, user=t.user)
    return [make_round(ctx, "forged", "vision" if hidden else None, 1, text, state, mentions, reply,
                       goal, out_of_view=out_of_view, ids=[pid, "forged"])]
