"""What a request is about, for vision and for the planner's first question: the objects and
kinds it names (`extract_mentions`), what it rules out (`ruled_out`, `without_ruled_out`), and
the question where it names nothing the robot knows (`unknown_request`).

The text itself is read by the reader (`runtime.contract.request`); this module asks it. Both
the runtime and datagen use these, so that training prompts carry the same mentions a real
request gets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from inteliplan.runtime.contract import Sighting, Turn, classify_message, msg_unknown
from inteliplan.runtime.contract.request import (  # noqa: F401  (the reader's parts, re-exported)
    Parts,
    Request,
    adjectives_before,
    attributes_after,
    content_words,
    correct_typos,
    read,
    read_parts,
    unknown_phrases,
    vocabulary,
)
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import Template, per_template

Feasibility = tuple[tuple[str, bool | None], ...]  # (object or kind, reachable; None: not seen)


def extract_mentions(text: str, template: Template) -> list[tuple[str, bool]]:
    """Objects and kinds the text names, in order (`Request.mentions`)."""
    return list(read(text, template).mentions)


def read_request(text: str, template: Template) -> tuple[list[tuple[str, bool]], frozenset[str]]:
    """`extract_mentions` and `ruled_out` of one text, from one reading of it."""
    request = read(text, template)
    return list(request.mentions), request.excluded


def ruled_out(text: str, template: Template) -> frozenset[str]:
    """The objects the text excludes (`Request.excluded`)."""
    return read(text, template).excluded


def without_ruled_out(vision: tuple[Sighting, ...], feasibility: Feasibility,
                      excluded: frozenset[str]) -> tuple[tuple[Sighting, ...], Feasibility]:
    """Vision and feasibility lines with what the person ruled out gone from each kind's
    candidates."""
    if not excluded:
        return vision, feasibility
    out = tuple(replace(s, instances=tuple(i for i in s.instances
                                           if not (s.is_category and base_name(i.name) in excluded)))
                for s in vision)
    return _with_fewer(vision, out, feasibility)


def as_asked(vision: tuple[Sighting, ...], feasibility: Feasibility, excluded: frozenset[str], task: str,
             user: str, history: tuple[Turn, ...], template: Template) -> tuple[tuple[Sighting, ...], Feasibility]:
    """A round's vision and feasibility narrowed as the person asked, the same in the runtime's
    episode and in datagen's rounds: what they ruled out gone (`without_ruled_out`), in the first
    round a kind said to be at a place kept there (`only_at_source`: guidance may have moved a
    thing since, or said where else to look), a kind the task (its first text) describes kept
    to what fits (`only_described`), and a kind the last question did not ask about kept to the
    candidates the answer names (`answered_beside`). `user`: this round's text."""
    vision, feasibility = without_ruled_out(vision, feasibility, excluded)
    if not history:
        vision, feasibility = only_at_source(vision, feasibility, read(user, template).source)
    else:
        vision, feasibility = answered_beside(vision, feasibility, history[-1].robot, user, template)
        vision, feasibility = answered_by_kind(vision, feasibility, history[-1].robot, user, template)
    return only_described(vision, feasibility, read(task, template))


def answered_beside(vision: tuple[Sighting, ...], feasibility: Feasibility, asked: str, answer: str,
                    template: Template) -> tuple[tuple[Sighting, ...], Feasibility]:
    """A kind the robot's question did not list, of which the answer names candidates, keeps
    only those: "the apple and the coke", to "I found apple and banana. Which one?" of "a piece
    of fruit and a drink", decides the drink too, and nobody is asked again."""
    named = {n for n, is_kind in read(answer, template).mentions if not is_kind}
    if not named:
        return vision, feasibility
    listed = set(classify_message(asked, template.lang).objects)
    return _kept_to(vision, feasibility, named, lambda s: not listed & {i.name for i in s.instances})


def answered_by_kind(vision: tuple[Sighting, ...], feasibility: Feasibility, asked: str, answer: str,
                     template: Template) -> tuple[tuple[Sighting, ...], Feasibility]:
    """The kind the robot's question listed, where the answer names only kinds of which some of
    its candidates are ("the one with caffeine", to "I found sprite, tea and juice. Which one?"),
    keeps only those: the answer chose by what the thing is like."""
    mentions = read(answer, template).mentions
    if not mentions or not all(is_kind for _, is_kind in mentions):
        return vision, feasibility
    listed = set(classify_message(asked, template.lang).objects)
    if any(not s.is_category and s.name in listed for s in vision):
        return vision, feasibility  # the answer names a candidate by its own words already
    kinds = {n for n, _ in mentions}
    members = set().union(*(template.members(k) for k in kinds))
    return _kept_to(vision, feasibility, members,
                    lambda s: s.name not in kinds and bool(listed & {i.name for i in s.instances}))


def _kept_to(vision: tuple[Sighting, ...], feasibility: Feasibility, names: set[str],
             narrowed: Callable[[Sighting], bool]) -> tuple[tuple[Sighting, ...], Feasibility]:
    """Each kind that `narrowed` picks out and that has candidates among `names` keeps only
    those."""
    out = tuple(replace(s, instances=tuple(i for i in s.instances if base_name(i.name) in names))
                if s.is_category and narrowed(s) and any(base_name(i.name) in names for i in s.instances)
                else s for s in vision)
    return _with_fewer(vision, out, feasibility)


def only_at_source(vision: tuple[Sighting, ...], feasibility: Feasibility,
                   source: str | None) -> tuple[tuple[Sighting, ...], Feasibility]:
    """A kind the request says where to find ("I keep my snacks in the drawer, bring me one"), of
    which none is in view there, reads as not seen: one elsewhere is not what was asked for, and
    the place may hold one out of view. A kind with a candidate there keeps them all, for the
    planner to choose by the place."""
    if source is None:
        return vision, feasibility
    elsewhere = {s.name for s in vision if s.is_category and s.instances
                 and all(i.location != source for i in s.instances)}
    if not elsewhere:
        return vision, feasibility
    return _with_fewer(vision, tuple(replace(s, instances=()) if s.name in elsewhere else s for s in vision),
                       feasibility)


def only_described(vision: tuple[Sighting, ...], feasibility: Feasibility,
                   request: Request) -> tuple[tuple[Sighting, ...], Feasibility]:
    """A kind the request describes by a word that tells the template's objects apart ("the spicy
    crisps": `spicy`, `adjectives_before`; "something crunchy and salty": `salty`,
    `attributes_after`) keeps only the candidates each such word describes; with none left it
    reads as not seen, since one it does not describe is not what was asked for (the multigrain
    chips for "the spicy crisps"), and the one asked for may lie out of view. A word that
    describes no object ("a quick bite") rules none out."""
    template, said = request.template, {}
    for words in (adjectives_before(request), attributes_after(request)):
        for kind, word in words.items():
            if tells_apart(word, template):
                said.setdefault(kind, []).append(word)
    if not said:
        return vision, feasibility
    out = tuple(replace(s, instances=tuple(i for i in s.instances
                                           if set(said[s.name]) <= described_by(base_name(i.name), template)))
                if s.is_category and s.name in said else s for s in vision)
    return _with_fewer(vision, out, feasibility)


def tells_apart(word: str, template: Template) -> bool:
    """Whether a word describes one of the template's objects ("yellow": the sponge), so that it
    can rule candidates out."""
    return any(word in described_by(o, template) for o in template.objects)


def described_by(obj: str, template: Template) -> frozenset[str]:
    """The words that say what an object is or is like: its attributes' names and phrases
    ("cold", "something fizzy"), and its own phrases and aliases."""
    return _descriptions(template).get(obj, frozenset())


@per_template
def _descriptions(template: Template) -> dict[str, frozenset[str]]:
    out = {}
    for obj, spec in template.objects.items():
        texts = [*spec.phrases, *spec.aliases, obj.replace("_", " ")]
        for a in spec.attributes:
            texts += [a.replace("_", " "), *template.attributes[a].phrases] if a in template.attributes else []
        out[obj] = content_words(" ".join(texts), template)
    return out


def _with_fewer(vision: tuple[Sighting, ...], out: tuple[Sighting, ...],
                feasibility: Feasibility) -> tuple[tuple[Sighting, ...], Feasibility]:
    """`out` (vision with some candidates gone) and its feasibility lines: a gone instance's line
    goes, unless another sighting still holds it, and a kind left with none reads as not seen, as
    vision reports it."""
    kept = {i.name for s in out for i in s.instances}
    gone = {i.name for s in vision for i in s.instances} - kept
    lines = [(n, f) for n, f in feasibility if n not in gone]
    lines += [(s.name, None) for s in out if s.is_category and not s.instances]
    return out, tuple(dict.fromkeys(lines))


def unknown_request(text: str, template: Template, holding: str | None) -> str | None:
    """The robot's question where a task names nothing it knows: no object, kind or place of the
    template, no direction, nothing in the hand to act on; or where it sends away things it names
    by no word the robot knows ("toss the empty cans in the trash": `Parts.unknown`). It names
    the phrase it does not know where an article leads one ("bring me the unicorn"); text with no
    word of the template or of the language file at all (another language, markup), or with no
    verb nor word of motion, gets the question without one."""
    request = read(text, template)
    places = [loc for loc in request.places if template.locations[loc].kind != "user"]
    if not holding and not request.mentions and request.parts.unknown:  # "toss the empty cans in the trash"
        return msg_unknown(template.lang, request.parts.unknown[0])
    if holding or request.mentions or places or request.directions:
        return None
    if request.unknown:
        return msg_unknown(template.lang, request.unknown[0])
    if request.places:
        return None  # "come to me": the person is the place
    # no word the robot knows, or no act it knows and nothing named ("I need to stay sharp"): it
    # asks, where a plan would only drive to the person
    return None if request.knows_any_word and request.asks_an_act else msg_unknown(template.lang, None)
