"""Whether an executed plan did what the request asked: `success` only when every part is done.

The episode loop asks this after every action of a plan ran. What is left makes the status
`partial: <what is left>` (exit status 1), and the robot says it: a part it did not know ("the
unicorn"), fewer things than the request counted ("two apples" with one delivered), a thing
it moved though the request said not to ("don't bring me the apple"), or a thing the request
sent somewhere that the plan did not put down ("put the sponge and the banana on the counter",
the sponge still in hand), or a thing the plan picked and carried off without putting it down
where the request names no place to end at, or a place the request's last clause sends the robot to that the plan
did not end at ("..., then come back to me"), or a thing no action handled that left its place
(the arm swept a bag off the table on the way to the banana). The request is read once
for it, by the reader (`runtime.grounding.read_parts`).
"""

from __future__ import annotations

from collections.abc import Callable

from inteliplan.runtime import contract as C
from inteliplan.runtime.grounding import Parts
from inteliplan.runtime.language import Language
from inteliplan.runtime.skills import SKILLS, Hand, after
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import Template

PARTIAL = "partial"
NO_PARTS = Parts()  # a request read as asking nothing beyond its mentions


def what_is_left(plan: C.Plan, results: list[dict], parts: Parts, template: Template,
                 knocked: dict[str, str] | None = None, open_now: frozenset[str] | None = None) -> list[str]:
    """The parts of the request the executed plan did not do, one phrase each. `knocked`: the
    things no action handled that left their place, each with the place it left (`knocked`);
    `open_now`: the containers open after the plan, for the request's closes and opens (None: not
    checked)."""
    lang = template.lang
    done = [a for a, r in zip(plan.actions, results, strict=False) if r["ok"]]
    left = [lang.say("left_unknown", phrase=phrase) for phrase in parts.unknown]
    left += [lang.say("left_knocked", obj=_words(base_name(n)), place=_words(at)) for n, at in (knocked or {}).items()]
    moved = {a.args[0] for a in done if SKILLS[a.skill].handles}
    left += [lang.say("left_prohibited", obj=name)
             for name in sorted({base_name(m) for m in moved} & parts.prohibited)]
    placed = {a.args[0] for a in done if SKILLS[a.skill].releases}
    left += [lang.say("left_kept", obj=_words(name)) for name in sorted({base_name(p) for p in placed} & parts.kept)]
    released = [(a.args[0], a.args[-1]) for a in done if SKILLS[a.skill].releases]
    for name, wanted in parts.counts.items():
        to = parts.targets.get(name, parts.to)
        got = {p for p, at in released if _is(p, name, template) and to in (None, at)}
        if len(got) < wanted:
            left.append(lang.say("left_count", obj=name, got=len(got), wanted=wanted))
    left += [lang.say("left_not_placed", obj=_words(base_name(p))) for p, at in released
             if at == parts.taken_from and base_name(p) not in parts.kept]  # taken out, then put back
    instead = {p for p, _ in released if base_name(p) in parts.instead}
    for name, _ in parts.moves:
        to = parts.targets.get(name, parts.to)
        if name in parts.counts or any(_is(p, name, template) and to in (None, at) for p, at in released):
            continue
        stand_in = next((p for p, at in released if p in instead and to in (None, at)), None)
        if stand_in is None:
            left.append(lang.say("left_not_placed", obj=_words(name)))
        else:
            instead.discard(stand_in)  # one part each
    if open_now is not None:
        left += [lang.say("left_still_open", place=_words(c)) for c in sorted(parts.shut & open_now)]
        left += [lang.say("left_still_closed", place=_words(c)) for c in sorted(parts.left_open - open_now)]
    carried, judged = _carried(done, parts.holds), {*parts.kept, *(n for n, _ in parts.moves), *parts.counts}
    end = _ends_at(done)
    if carried and not any(_is(carried, n, template) for n in judged) and end != parts.end_at:
        left.append(lang.say("left_carried", obj=_words(base_name(carried))))
    if parts.end_at and done and end != parts.end_at:
        left.append(lang.say("left_not_at", place=_words(parts.end_at)) if parts.end_at != template.user
                    else lang.say("left_not_back"))
    return left


def knocked(before: dict[str, str | None], now: dict[str, str | None], plan: C.Plan, results: list[dict],
            scene_name: Callable[[str], str]) -> dict[str, str]:
    """The objects that left their place though no executed action handled them, each with the
    place it left: the plan moved what the request did not ask for. `scene_name` maps the
    plan's names (perception's, "apple_1") to the scene's, which `before` and `now` use."""
    handled = {scene_name(a.args[0]) for a, r in zip(plan.actions, results, strict=False)
               if r["ok"] and SKILLS[a.skill].handles}
    return {n: at for n, at in before.items() if n not in handled and at is not None and now.get(n) != at}


def _words(name: str) -> str:
    return name.replace("_", " ")


def _carried(done: list, holds: bool) -> str | None:
    """The thing the plan picked and then drove somewhere without putting it down: it was taken
    for someone or somewhere, and none got it ("need the paper towels" driven to the person and
    kept in hand). A thing picked and held where it was picked is, where the request has no word
    of taking into the hand (`holds`: "pick up the apple" has)."""
    held, drove = None, False
    for action in done:
        definition = SKILLS[action.skill]
        if definition.releases:
            held = None
        elif definition.grasps:
            held, drove = action.args[0], False
        drove = drove or held is not None and definition.drives
    return held if drove or not holds else None


def _ends_at(done: list) -> str | None:
    """Where the executed actions left the robot, as the skills' definitions say (a pick leaves
    it where it stood: the place before)."""
    hand, at = Hand(), None
    for action in done:
        hand = after(hand, action)
        at = hand.at or at
    return at


def _is(instance: str, name: str, template: Template) -> bool:
    base = base_name(instance)
    return base == name or (base in template.objects and template.objects[base].is_a(name))


def partial_status(left: list[str]) -> str:
    return f"{PARTIAL}: " + "; ".join(left)


def msg_left(lang: Language, left: list[str]) -> str:
    return lang.say("left", left=lang.messages["left_separator"].join(left))


def msg_prohibited(lang: Language, names: list[str]) -> str:
    """A request that only says what not to do: the robot leaves it be, and asks."""
    return lang.say("prohibited", listed=lang.join([lang.say("the_thing", obj=n) for n in names]))


def moved_nothing_asked(plan: C.Plan, mentions: list[tuple[str, bool]], template: Template,
                        parts: Parts = NO_PARTS) -> bool:
    """The request names objects or categories, or asks for a thing without naming it ("bring me
    something": `Parts.some_thing`), and the plan picks or places none of them (a request that
    names none and asks for none, such as going somewhere, is not judged)."""
    moved = {base_name(a.args[0]) for a in plan.actions if SKILLS[a.skill].handles}
    if not mentions:
        return parts.some_thing and not moved
    for name, is_category in mentions:
        if name in moved or is_category and any(
                template.objects[m].is_a(name) for m in moved if m in template.objects):
            return False
    return True
