"""Ambiguity and the person's choice: several candidates, a side, any of them, a source."""

from __future__ import annotations

from dataclasses import replace

from inteliplan.datagen.families.common import (
    Ctx,
    Round,
    Unfit,
    category_members,
    contrast,
    dress,
    fetch_actions,
    fetch_goal,
    grounded,
    guidance,
    kind_phrase,
    loc_phrase,
    make_round,
    obj_phrase,
    phrasing,
    pick_objects,
    plan,
    request,
    twin_places,
    world,
)
from inteliplan.runtime import contract as C
from inteliplan.runtime.contract import Turn
from inteliplan.runtime.symbolic_world import (
    WorldState,
    observe,
)


def _choose_side(ctx: Ctx, state: WorldState, o: str, r_prev: Round, hist, ids,
                 index: int) -> list[Round]:
    """The person picks an instance by its side; one round per side, in one phrasing. Only the
    side word differs between them, so it is what decides the object (with one random side per
    draw the model chose between instances at chance, 31-53% on the splits)."""
    t = ctx.template
    inst = [i for s in r_prev.inputs.vision if s.name == o for i in s.instances]
    ctx.rng.shuffle(inst)
    pattern, gid = phrasing(ctx, ctx.phrases.guidance["choose_side"], "guide_choose_side")
    rounds = []
    for chosen in inst:
        reply = plan(fetch_actions(state, chosen.name, t.user))
        rounds.append(make_round(ctx, "reference_choose_side", "ambiguous_reference", index,
                                 pattern.format(s=chosen.side), state, r_prev.mentions, reply,
                                 fetch_goal(chosen.name, user=t.user), hist, ids=[*ids, gid]))
    return rounds


def ambiguous_reference(ctx: Ctx) -> list[Round]:
    t, (o,) = ctx.template, pick_objects(ctx, 1)
    twins = twin_places(ctx, o, ctx.rng.choice((2, 2, 3)))
    state = world(ctx, twins)
    text, pid = request(ctx, "fetch", x=obj_phrase(ctx, o))
    vision, _ = observe(t, state, ((o, False),))
    msg = C.Message(C.msg_several(ctx.template.lang, o, vision[0].instances))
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
        placed.update(twin_places(ctx, chosen, 2))
    state = world(ctx, placed, avoid_categories=[cat])
    text, pid = request(ctx, "fetch", x=kind_phrase(ctx, cat))
    vision, _ = observe(t, state, ((cat, True),))
    names = tuple(i.name for i in vision[0].instances)
    msg = C.Message(C.msg_candidates(ctx.template.lang, names))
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
    msg2 = C.Message(C.msg_several(ctx.template.lang, chosen, v2[0].instances))
    r2 = make_round(ctx, "task_then_reference", "ambiguous_reference", 2, g, state, mentions,
                    msg2, None, hist, ids=[pid, gid])
    g2, gid2 = guidance(ctx, "choose_item", x=obj_phrase(ctx, chosen))  # as in ambiguous_reference
    r2b = make_round(ctx, "task_then_reference", "ambiguous_reference", 2, g2, state, mentions,
                     msg2, None, hist, ids=[pid, gid2])
    r3s = _choose_side(ctx, state, chosen, r2, (*hist, Turn(g, msg2.text)), [pid, gid], 3)
    return [r1, r2, r2b, *r3s]


def two_round_choice(ctx: Ctx) -> list[Round]:
    return ambiguous_task(ctx, twin_choice=True)


def any_choice(ctx: Ctx) -> list[Round]:
    """A kind with several candidates; the person leaves the choice to the robot: the first one."""
    t = ctx.template
    kinds = [k for k in t.kinds() if len([o for o in ctx.pool if t.objects[o].is_a(k)]) >= 2]
    if not kinds:
        raise Unfit("no kind with two members")
    k = ctx.rng.choice(kinds)
    members = ctx.rng.sample([o for o in ctx.pool if t.objects[o].is_a(k)], 2)
    state = world(ctx, {m: ctx.rng.choice(t.surfaces) for m in members}, avoid_categories=[k])
    text, pid = request(ctx, "fetch", x=kind_phrase(ctx, k))
    mentions = grounded(ctx, text, [(k, True)])
    vision, _ = observe(t, state, tuple(mentions))
    names = tuple(i.name for i in vision[0].instances)
    msg = C.Message(C.msg_candidates(ctx.template.lang, names))
    r1 = make_round(ctx, "any_choice", "ambiguous_task", 1, text, state, mentions, msg, None, ids=[pid])
    g = ctx.rng.choice(ctx.phrases.any_choice)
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
    options = ctx.phrases.source_choice
    i = ctx.rng.randrange(len(options))
    text = dress(ctx, options[i].format(k=kind_phrase(ctx, c), l=loc_phrase(ctx, spots[0])))
    mentions = grounded(ctx, text, [(c, True)])
    reply = plan(fetch_actions(state, members[0], t.user))
    return [make_round(ctx, "source_choice", None, 1, text, state, mentions, reply,
                       fetch_goal(members[0], user=t.user), ids=[f"source/{i}"])]
