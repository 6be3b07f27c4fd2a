"""What a request is about, for vision and for the planner's first question: the objects and
kinds it names (`extract_mentions`), what it rules out (`ruled_out`, `without_ruled_out`), and
the question where it names nothing the robot knows (`unknown_request`).

The text itself is read by the reader (`runtime.contract.request`); this module asks it. Both
the runtime and datagen use these, so that training prompts carry the same mentions a real
request gets.
"""

from __future__ import annotations

from dataclasses import replace

from inteliplan.runtime.contract import Sighting, msg_unknown
from inteliplan.runtime.contract.request import (  # noqa: F401  (the reader's parts, re-exported)
    Parts,
    content_words,
    correct_typos,
    read,
    read_parts,
    unknown_phrases,
    vocabulary,
)
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import Template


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


def without_ruled_out(vision: tuple[Sighting, ...], feasibility: tuple[tuple[str, bool | None], ...],
                      excluded: frozenset[str]) -> tuple[tuple[Sighting, ...], tuple[tuple[str, bool | None], ...]]:
    """Vision and feasibility lines with what the person ruled out gone from each kind's
    candidates; a kind left with none reads as not seen, as vision reports it."""
    if not excluded:
        return vision, feasibility
    out, dropped = [], set()
    for s in vision:
        keep = tuple(i for i in s.instances if not (s.is_category and base_name(i.name) in excluded))
        dropped |= {i.name for i in s.instances} - {i.name for i in keep}
        out.append(replace(s, instances=keep))
    kept = {i.name for s in out for i in s.instances}
    lines = [(n, f) for n, f in feasibility if n not in dropped or n in kept]
    for s in out:
        if s.is_category and not s.instances and (s.name, None) not in lines:
            lines.append((s.name, None))
    return tuple(out), tuple(dict.fromkeys(lines))


def only_at_source(vision: tuple[Sighting, ...], feasibility: tuple[tuple[str, bool | None], ...],
                   source: str | None) -> tuple[tuple[Sighting, ...], tuple[tuple[str, bool | None], ...]]:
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
    out = tuple(replace(s, instances=()) if s.name in elsewhere else s for s in vision)
    gone = {i.name for s in vision if s.name in elsewhere for i in s.instances}
    kept = {i.name for s in out for i in s.instances}
    lines = [(n, f) for n, f in feasibility if n not in gone or n in kept]
    lines += [(k, None) for k in sorted(elsewhere) if (k, None) not in lines]
    return out, tuple(dict.fromkeys(lines))


def unknown_request(text: str, template: Template, holding: str | None) -> str | None:
    """The robot's question where a task names nothing it knows: no object, kind or place of the
    template, no direction, nothing in the hand to act on. It names the phrase it does not know
    where an article leads one ("bring me the unicorn"); text with no word of the template or of
    the language file at all (another language, markup) gets the question without one."""
    request = read(text, template)
    places = [loc for loc in request.places if template.locations[loc].kind != "user"]
    if holding or request.mentions or places or request.directions:
        return None
    if request.unknown:
        return msg_unknown(template.lang, request.unknown[0])
    if request.places:
        return None  # "come to me": the person is the place
    return None if request.knows_any_word else msg_unknown(template.lang, None)
