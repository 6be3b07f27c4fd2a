"""The reader: what a person's text asks, read once, through the template's words (phrases,
aliases, cues) and the language file's lists (`robot_templates/lang/<code>.json`).

`read(text, template)` gives one `Request`: the objects, kinds and attributes it names (for
vision to look for), what it rules out, the places it names (and which of them as a source),
its cues (delivery, disposal, a count, "all", a side, "you choose", stop), its content words,
the phrases it names that nothing holds, and its `Parts` (what must be true for it to be done).
`read_cues(text, lang)` gives the cues alone where no template is at hand. Every rule of the
contract, the choice, the episode and the judgement read a request through these two; no other
module lowercases or matches a person's text (tests/runtime/test_request.py).

Word sense: a template word counts only where it stands as that word. A modal beside a subject
("can you ...", "if you can") names no `can`; an object named as the measure of another ("a can
of coke") is no mention of its own; a word for the speaker in a request to throw something away
("toss the sponge for me") is no delivery. `correct_typos` mends a word one slip from a word of
the template ("bananna", "dinning") before the text is read.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import cache, cached_property

from inteliplan.runtime.contract.inputs import FIELDS
from inteliplan.runtime.language import Language
from inteliplan.runtime.template import Template, per_template


@dataclass(frozen=True)
class Cues:
    """What the language's lists find in a text, with no template needed."""

    delivery: bool  # a cue of delivery ("me", "here", "bring")
    delivery_verb: bool  # a verb of bringing ("bring", "hand me")
    disposal: bool  # a word of throwing away
    for_speaker: bool  # a disposal whose only cues of delivery are words for the speaker ("toss it for me")
    count: int | None  # the number asked for ("two", "both")
    every: bool  # "all", "every", "both"
    any_choice: bool  # the choice left to the robot ("any of them", "you pick")
    side: str | None  # the one side named ("the left one")
    stop: bool  # the whole text asks to stop ("never mind")
    negation: bool  # a word of negation ("not", "without")


def read_cues(text: str, lang: Language) -> Cues:
    return _memo(_CUES, (lang, text), lambda: _cues(text, lang))  # a Language hashes by identity


def _cues(text: str, lang: Language) -> Cues:
    sides = {a or b for a, b in lang.side.findall(text.lower())}
    # a throw aimed at the speaker ("toss me the kitchen roll") hands the thing over
    disposal = any(not _aimed_at_speaker(text, m, lang) for m in lang.disposal.finditer(text))
    verb = lang.delivery_verb.search(text) is not None
    return Cues(_delivery(text, lang, verb), verb,
                disposal, disposal and _speaker_only(text, lang), _count(text, lang),
                lang.all_of.search(lang.all_idiom.sub(" ", text)) is not None, lang.any_choice.search(text) is not None,
                sides.pop() if len(sides) == 1 else None, lang.stop.match(text) is not None,
                lang.negation.search(text) is not None)


def _aimed_at_speaker(text: str, m: re.Match[str], lang: Language) -> bool:
    """Is the word of throwing at `m` followed by a word for the speaker ("toss me", "chuck us")?"""
    after = text[m.end():].split()[:1]
    return bool(after) and after[0].lower() in lang.words["speaker"]


def _delivery(text: str, lang: Language, verb: bool) -> bool:
    """A cue of delivery, but where the text asks the robot to keep the thing in its own hand,
    only a verb of bringing or a word for the speaker is one: "get the cherry in your gripper"
    asks for a pick ("get" and "hand" are delivery cues elsewhere), "hold it for me" a delivery."""
    if lang.keeping.search(text) is None or verb:  # someone else's wish is brought too ("the kids want a treat")
        return verb or lang.delivery.search(text) is not None or _words_in(text, lang, "others")
    return _speaker(text, lang)


def _count(text: str, lang: Language) -> int | None:
    for word in re.findall(r"[a-z0-9]+", text.lower()):
        if word in lang.counts:
            return lang.counts[word]
    return None


def _speaker_only(text: str, lang: Language) -> bool:
    """Are all of the text's delivery cues words for the speaker (the language's `speaker`), and
    none of them the one a verb of throwing is aimed at ("toss me the sponge" is a delivery)?"""
    for m in lang.delivery.finditer(text):
        if m.group(0).lower() not in lang.words["speaker"]:
            return False
        before = text[:m.start()].split()
        if before and lang.disposal.fullmatch(before[-1]):
            return False
    return True


@dataclass(frozen=True, eq=False)
class Request:
    """One text as the template reads it. Each part is read the first time it is asked for."""

    text: str
    template: Template = field(repr=False)

    @cached_property
    def cues(self) -> Cues:
        return read_cues(self.text, self.template.lang)

    @cached_property
    def _scanned(self) -> tuple[tuple[tuple[str, bool], ...], frozenset[str], tuple[Span, ...]]:
        found, excluded, spans = _scan(self.text, self.template)
        return tuple(found), excluded, spans

    @property
    def mentions(self) -> tuple[tuple[str, bool], ...]:
        """Objects and kinds the text names, as (name, is_kind), in the order it names them;
        longest phrase first, so "the coke can" is one mention. A kind none of whose phrases
        appears word for word counts where all of one phrase's content words do ("something to
        clean the table with"). A cue ("I'm parched") names its kind where the text names no
        object of it; the objects it then names that are not of a cued kind are context ("I
        spilled the juice"), not what to fetch. Of two kinds with members in common, the
        narrower stands ("a fizzy drink": soda). What a negation rules out is no mention."""
        return self._scanned[0]

    @property
    def excluded(self) -> frozenset[str]:
        """The objects the text rules out: each object, kind or cue it names after one of the
        language file's negations, in the same clause ("a drink, but not a soda", "something to
        eat without sugar"). Vision then leaves them out of a kind's candidates."""
        return self._scanned[1]

    @cached_property
    def places(self) -> tuple[str, ...]:
        """Locations the text names, through the template's phrases, with or without the
        article, or by their own name; longest first ("the kitchen counter" is not also "the
        counter")."""
        return _locations(self.text, self.template, sources=True)

    @cached_property
    def destinations(self) -> tuple[str, ...]:
        """`places` but one named as where something comes from ("from the table", "out of the drawer")."""
        return _locations(self.text, self.template, sources=False)

    @cached_property
    def source(self) -> str | None:
        """The one place the text names only as where things are ("from the table", "I keep my
        snacks in the drawer"), not as where one goes, nor the person, nor where someone else is;
        None for none or several."""
        named = [p for p in self.places if self.template.locations[p].kind != "user"]
        # where someone else is ("my son is at the table and wants a snack") is where a thing goes
        someone = _person_at(self.text, self.template)
        sources = [p for p in named if p not in self.destinations and p != someone]
        if not sources and len(named) == 1 and self.template.lang.from_pronoun.search(self.text):
            return named[0]  # "check the drawer and bring me a fruit from it"
        return sources[0] if len(sources) == 1 else None

    @cached_property
    def bare(self) -> bool:
        """Does the text only name what the person wants ("a coke, please", "something to eat that
        isn't chips")? No place, no verb, only an article or a word of politeness before the
        first thing: the person wants it brought."""
        things = [s for s in self.spans if s.sort in ("object", "kind")]
        if not things or self.destinations or any(step.intent != "name" for step in self.steps):
            return False
        # a place named only as where the thing is, in a clause of its own ("sponge please, it's
        # on the table"), sends nothing; in the thing's clause it may say where it belongs ("the
        # pretzels should be kept in the drawer")
        breaks = self.template.lang.clause_break
        if not all(breaks.search(self.text, things[-1].end, s.start) for s in self.spans if s.sort == "place"):
            return False
        if all(s.cued for s in things) and not self.template.lang.verb.search(self.text):
            return True  # a need told with no act ("there are crumbs everywhere"): it is brought
        words = self.template.lang.words
        # words before a comma address the robot or give context ("hey robot, a bottle of water")
        before = re.findall(r"[\w']+", self.text[:things[0].start].rsplit(",", 1)[-1].lower())
        article = max((i for i, w in enumerate(before) if w in words["articles"]), default=len(before))
        lead = " ".join(before[:article])  # "how about" of "how about a nice cold drink"
        # a count and its measure ("two cans of soda please") say how many, as an article would;
        # a word of wanting with no one to want it ("need the paper towels asap") leads in as well
        measures = {*words["politeness"], *words["empty_words"], *self.template.lang.counts,
                    *words["of_words"]} | _measure_words(self.template)
        # "something to wipe up this mess": a thing wanted for what the cue after it tells
        for_cue = things[0].cued and bool(before) and before[0] in words["thing_words"]
        return all(w in measures for w in lead.split()) or lead in words["bare_leads"] or for_cue

    @cached_property
    def words(self) -> tuple[str, ...]:
        return tuple(_lower(self.text).split())

    @cached_property
    def content(self) -> frozenset[str]:
        """The words that can say what a thing is (`content_words`)."""
        return content_words(self.text, self.template)

    @cached_property
    def unknown(self) -> tuple[str, ...]:
        """Each phrase where an article leads a word that neither the template nor the language
        file holds ("the unicorn")."""
        return unknown_phrases(self.text, self.template)

    @cached_property
    def knows_any_word(self) -> bool:
        """Whether any word is one of the template's or the language file's (not so for another
        language, or markup)."""
        return any(w in _known_words(self.template) for w in self.words)

    @cached_property
    def asks_an_act(self) -> bool:
        """Whether the text has a verb or a word of motion ("bring me something", "come over"), or
        says stop or leaves a choice: a text with none ("I'm studying late and need to stay
        sharp") asks no act the robot knows, where it names no thing or place either. A particle of
        motion alone (the language's `particles`: "I knocked my coffee over") asks none."""
        cues, lang = self.cues, self.template.lang
        particles = set(lang.words["particles"])
        acts = any(m.group(0).lower() not in particles for m in lang.verb.finditer(self.text))
        return bool(acts or cues.stop or cues.any_choice)

    @cached_property
    def directions(self) -> bool:
        """Whether the text names one of the template's directions ("turn left")."""
        return bool(set(self.words) & set(self.template.directions))

    @cached_property
    def parts(self) -> Parts:
        return read_parts(self.text, self.template)

    @cached_property
    def spans(self) -> tuple[Span, ...]:
        """Where the text names each thing, place and unknown phrase, in the text's order: the
        mentions before the narrowest kind is taken, and not what a negation rules out."""
        places = tuple(Span(a, b, name, "place") for name, a, b, _ in _location_hits(self.text, self.template))
        lowered = self.text.lower()
        unknown = tuple(Span(i, i + len(p), p, "unknown") for p in self.unknown
                        for i in [lowered.find(p)] if i >= 0)
        return tuple(sorted((*self._scanned[2], *places, *unknown), key=lambda s: (s.start, -s.end)))

    @cached_property
    def steps(self) -> tuple[Step, ...]:
        """The request's clauses in order, each with its intent and what it names (`Step`)."""
        return _steps(self)

    def to_dict(self) -> dict:
        """What the trace records of the reading."""
        return {"mentions": [list(m) for m in self.mentions], "excluded": sorted(self.excluded),
                "places": list(self.places), "destinations": list(self.destinations),
                "spans": [asdict(s) for s in self.spans], "steps": [asdict(s) for s in self.steps],
                "unknown": list(self.unknown)}


@dataclass(frozen=True)
class Span:
    start: int  # characters of the text, end exclusive
    end: int
    name: str  # the object, kind or place; for an unknown phrase, the phrase
    sort: str  # object | kind | place | unknown
    cued: bool = False  # a kind read from a cue word ("spilled": cleaning), not from its name


@dataclass(frozen=True)
class Step:
    """One clause of a request: its characters, what it asks, and the things and places it
    names. The intent, from the clause's cues: `stop`, `choose` (it leaves the choice to the
    robot), `open` or `close`, `dispose`, `put` (a thing to a place that is not the person),
    `deliver` (to the person), `visit` (a place or a motion, and no thing), `name` (a thing and
    no cue: "the apple, please"), else `other`. A clause with no verb of its own goes on the one
    before ("bring the tea and the water bottle to the table" is one step), and a first one
    leads into the next ("the chips on the table are stale, get rid of them")."""

    start: int
    end: int
    intent: str
    mentions: tuple[str, ...]
    places: tuple[str, ...]
    to: tuple[str, ...]  # the places it sends things to: not a source, not the person


def _steps(request: Request) -> tuple[Step, ...]:
    text, template = request.text, request.template
    inside = [(s.start, s.end) for s in request.spans]
    cuts = [m for m in template.lang.clause_break.finditer(text)
            if not any(a <= m.start() < b for a, b in inside)]  # "salt and vinegar chips" is one thing
    bounds = [0, *(x for m in cuts for x in (m.start(), m.end())), len(text)]
    clauses: list[tuple[int, int]] = []
    verb = template.lang.verb.search  # in a clause with its places blanked: "the close counter"
    hits = _location_hits(text, template)
    for a, b in zip(bounds[::2], bounds[1::2], strict=True):
        if not text[a:b].strip(" ,;.!?"):
            continue
        verbs = _masked(text, request.spans, a, b)
        # a clause led by a word of motion, with no thing of its own, moves the robot ("..., then
        # go to the far counter"): a step of its own, whose place is none of the things' before
        # it (not "... and move it to the table")
        led = (template.lang.motion.match(text[a:b].lstrip(" ,;.!?")) is not None
               and not _names_thing(request, a, b) and not _words_in(text[a:b], template.lang, "object_pronouns"))
        # a thing sent to a place with no verb, after a step that has its own place ("bin the
        # sponge, mug to table"): a step of its own; not so "bring the tea and the water bottle
        # to the table", one step with one place
        led = led or bool(clauses and _names_thing(request, a, b) and not verb(verbs)
                          and _sent_with_words(text[a:b], template) and _has_own_place(request, *clauses[-1]))
        verbless = clauses and (not verb(verbs) or _points_back(request, a, b, verbs)
                                or _particles_only(request, a, b, verbs) and not _names_place(request, *clauses[-1]))
        before = clauses and not verb(_masked(text, request.spans, *clauses[-1]))
        opening = (before and len(clauses) == 1
                   and not (_names_thing(request, *clauses[0]) and _names_thing(request, a, b)))
        # one verb, after the things of both ("I need the sponge and the water bottle brought
        # to the counter"): the verbless clause before holds the first of its things
        shared = before and _names_thing(request, *clauses[-1]) and _verb_follows_thing(request, a, b, verbs)
        # no verb of its own, or no thing but the one before: it goes on ("the tea and the water
        # bottle", "pick up the apple and put it in the bowl"), or leads in ("the chips are
        # stale, bin them")
        if (verbless or opening or shared) and not led:
            clauses[-1] = (clauses[-1][0], b)
        else:
            clauses.append((a, b))
    out = []
    for a, b in clauses:
        while a < b and not text[a].isalnum():
            a += 1
        while b > a and not text[b - 1].isalnum():
            b -= 1
        spans = [s for s in request.spans if a <= s.start < b]
        things = tuple(dict.fromkeys(s.name for s in spans if s.sort in ("object", "kind")))
        places = tuple(dict.fromkeys(s.name for s in spans if s.sort == "place"))
        # the request's places, not the clause's alone: "there" points back before the clause
        sent = [(p, start) for p, start, _, source in hits
                if a <= start < b and not source and template.locations[p].kind != "user"]
        to = tuple(dict.fromkeys(p for p, _ in sent))
        verbs = _masked(text, spans, a, b)
        first_verb = template.lang.verb.search(verbs)
        after = _after_thing(spans, sent, a + first_verb.start() if first_verb else a)
        intent = _intent(text[a:b], verbs, template, things, places, after)
        if things or places or intent != "other":
            out.append(Step(a, b, intent, things, places, to))
    return tuple(out)


def _after_thing(spans: list[Span], sent: list[tuple[str, int]], verb: int) -> tuple[str, ...]:
    """The places the clause sends to (`sent`: each with where it is named) named after its first
    thing and after its first verb (at `verb`): a put's place follows what it puts ("check the
    drawer for an energy bar and bring it over" puts nothing in the drawer) and the verb that puts
    it ("see the tea on the table? bring it here": the table is where the tea stands)."""
    first = min((s.start for s in spans if s.sort in ("object", "kind")), default=None)
    if first is None:
        return tuple(dict.fromkeys(p for p, _ in sent))
    return tuple(dict.fromkeys(p for p, start in sent if start > max(first, verb)))


def _points_back(request: Request, a: int, b: int, verbs: str) -> bool:
    """Does the clause act on a thing only by a pronoun ("put it in the bowl"), and open or close
    nothing ("close it" points back to a container)? Its thing is the clause's before. `verbs`:
    the clause with its places blanked."""
    lang = request.template.lang
    if _names_thing(request, a, b) or lang.opening.search(verbs) or lang.closing.search(verbs):
        return False
    return _words_in(request.text[a:b], lang, "object_pronouns")


def _particles_only(request: Request, a: int, b: int, verbs: str) -> bool:
    """Is each verb word of the clause a word of motion right after one of its things ("bring the
    seven up and the pepsi over to the table": "over" is the verb's particle, not a verb)? The
    clause goes on with the verb before, where that names no place of its own ("bring me the
    apple and the pepsi back to the table" sends the apple to the person). `verbs`: the clause
    with its places blanked."""
    lang = request.template.lang
    ends = {s.end for s in request.spans if a <= s.start < b and s.sort in ("object", "kind")}
    words = list(lang.verb.finditer(verbs))
    return bool(words) and all(lang.motion.fullmatch(m.group(0)) and a + len(verbs[:m.start()].rstrip()) in ends
                               for m in words)


def _has_own_place(request: Request, a: int, b: int) -> bool:
    """Does the clause send its thing somewhere by itself: it names a place but the person
    ("bring me the tea and the water to the table" is one step), or throws away ("bin the
    sponge")?"""
    user = request.template.user
    return (any(a <= s.start < b and s.sort == "place" and s.name != user for s in request.spans)
            or read_cues(request.text[a:b], request.template.lang).disposal)


def _names_place(request: Request, a: int, b: int) -> bool:
    """Does the text name a place between `a` and `b` ("bring me the apple": the person)?"""
    return any(a <= s.start < b and s.sort == "place" for s in request.spans)


def _verb_follows_thing(request: Request, a: int, b: int, verbs: str) -> bool:
    """Does the clause name a thing before its first verb ("the water bottle brought to the
    table")? `verbs`: the clause with its places blanked."""
    first = request.template.lang.verb.search(verbs)
    return first is not None and any(a <= s.start < a + first.start() and s.sort in ("object", "kind")
                                     for s in request.spans)


def _names_thing(request: Request, a: int, b: int) -> bool:
    """Does the text name an object or kind between `a` and `b`? A verbless first clause that
    names a thing, before one that names its own ("I'd like the apple, and put the sponge on
    the counter"), is a step of its own; before one that only points back ("the chips are
    stale, get rid of them"), it leads in."""
    return any(a <= s.start < b and s.sort in ("object", "kind") for s in request.spans)


def _masked(text: str, spans: list[Span], a: int, b: int) -> str:
    """The clause with the places it names blanked: a place's words are no verb ("move the apple
    to the close counter" closes nothing)."""
    chars = list(text[a:b])
    for s in spans:
        if s.sort == "place" and a <= s.start and s.end <= b:
            chars[s.start - a:s.end - a] = " " * (s.end - s.start)
    return "".join(chars)


def _intent(clause: str, verbs: str, template: Template, things: tuple[str, ...], places: tuple[str, ...],
            to: tuple[str, ...]) -> str:
    """`verbs`: the clause with its places blanked, where its verbs are read ("the close counter" closes nothing)."""
    cues, lang = read_cues(clause, template.lang), template.lang
    if cues.stop:
        return "stop"
    if cues.any_choice and not things:
        return "choose"
    if _asks(lang.opening, verbs, lang):
        return "open"
    if _asks(lang.closing, verbs, lang):
        return "close"
    if cues.disposal:
        # "the bowl looks empty": a state of a place that is no bin, with no thing to throw away
        told = not things and places and not _words_in(clause, lang, "object_pronouns") and not any(
            template.locations[p].kind == "disposal" for p in places)
        return "other" if told else "dispose"
    if things and to and lang.verb.search(verbs):  # "the chips on the table": where they stand
        return "put"
    if things and to and _sent_with_words(clause, template):  # "(1) coke to table (2) pepsi to me"
        return "put"
    if things and template.user in places and lang.verb.search(verbs):  # "take the apple to the user"
        return "deliver"
    if cues.delivery_verb:
        return "deliver"
    if not things and (places or lang.motion.search(clause)):
        return "visit"  # "come back to me", "come back" too
    if cues.delivery:
        return "deliver"
    return "name" if things else "other"


def _sent_with_words(clause: str, template: Template) -> bool:
    """Does a word that sends a thing somewhere (the language's `sending`: "to", "into") come
    before each place the clause names but the person's? A list with no verbs pairs each thing
    with its place so; "the chips on the table" says where they stand."""
    lang = template.lang
    skip = set(lang.words["articles"])
    starts = [a for name, a, _, source in _location_hits(clause, template)
              if not source and template.locations[name].kind != "user"]
    for a in starts:
        before = [w for w in _lower(clause[:a]).split() if w not in skip]
        if not before or before[-1] not in lang.words["sending"]:
            return False
    return bool(starts)


def _asks(pattern: re.Pattern[str], verbs: str, lang: Language) -> bool:
    """Does a word of `pattern` in the clause ask for its action, not tell a state after a word
    of being ("close the drawer, it's been left open": the drawer is open now), nor after an
    article, where it says what its noun is like ("it's in the open drawer")?"""
    stated = set(lang.words["whereabouts"]) | set(lang.words["articles"])
    return any(not set(verbs[:m.start()].lower().split()[-1:]) & stated for m in pattern.finditer(verbs))


def _adjectival(before: str, lang: Language) -> bool:
    """Does a verb's word, after `before`, follow an article: a word that says what its noun is
    like ("the open drawer"), not an action?"""
    return bool(set(before.lower().split()[-1:]) & set(lang.words["articles"]))


_CACHE = 4096  # texts per memo; a full memo starts again
_READ: dict[tuple[str, str, str], Request] = {}
_CUES: dict[tuple[Language, str], Cues] = {}


def _memo(cache: dict, key, make: Callable):
    if key not in cache:
        if len(cache) > _CACHE:
            cache.clear()
        cache[key] = make()
    return cache[key]


def read(text: str, template: Template) -> Request:
    """The text read by the template, as corrected (`corrected`); the same object for the same
    text and template."""
    return _memo(_READ, (template.name, template.sha256, text), lambda: Request(corrected(text, template), template))


def corrected(text: str, template: Template) -> str:
    """The text with each thing taken back dropped: from the last thing named before a word of
    correction to the first thing named after it ("bring me the apple, no wait, the banana" reads
    as "bring me the banana"); where a verb follows the correction, what follows is the request
    ("throw the sponge away... actually just bring me the paper towels"). A correction with no
    thing on both sides changes nothing ("the apple, actually make that two")."""
    for m in template.lang.correction.finditer(text):
        spans = [s for s in _scan(text, template)[2] if s.sort in ("object", "kind")]
        before = [s for s in spans if s.end <= m.start()]
        after = [s for s in spans if s.start >= m.end()]
        if not (before and after):
            continue
        if template.lang.verb.search(text, m.end(), after[0].start):  # "... actually just bring me the towels"
            # a request of its own, in place of the last step before it: of "bin the chips and
            # then wipe the table, actually just bring me the sponge" the chips stay binned
            start = _last_step_start(text, before, m.start(), template)
            return corrected(f"{text[:start]} {text[m.end():].lstrip(' ,')}".lstrip(), template)
        return corrected(text[:before[-1].start] + text[after[0].start:], template)
    return text


def _last_step_start(text: str, things: list[Span], end: int, template: Template) -> int:
    """Where the last step before `end` begins (`things`: those named before `end`): after the
    last clause break with a thing named before it and a word of its own after it, besides
    things and function words ("..., and then wipe the table with the sponge"); 0 where the text
    before is one step ("bring me the apple and the banana, actually just bring me the coke").
    A clause after the last thing is a step of its own where it points back to none ("bring me
    the orange and then wipe... I mean bring the sponge" keeps the orange; "throw the sponge
    away and then bring me a new one... actually just ..." takes the sponge back too)."""
    plain, blank = function_words(template), list(text)
    for a, b in [(s.start, s.end) for s in things] + [(a, b) for _, a, b, _ in _location_hits(text, template)]:
        blank[a:b] = " " * (b - a)
    pointers = {*template.lang.words["object_pronouns"], *template.lang.words["empty_words"]}
    for m in reversed(list(template.lang.clause_break.finditer(text, 0, end))):
        words = set(re.findall(r"[a-z']+", "".join(blank[m.end():end]).lower()))
        if m.start() >= things[-1].end and words & pointers:
            continue
        if any(s.end <= m.start() for s in things) and words - plain:
            return m.end()
    return 0


def _locations(text: str, template: Template, sources: bool) -> tuple[str, ...]:
    return tuple(dict.fromkeys(name for name, _, _, source in _location_hits(text, template)
                               if sources or not source))


def _location_hits(text: str, template: Template) -> list[tuple[str, int, int, bool]]:
    """Each place phrase the text holds, longest phrase first: (place, start, end, named as a
    source). A shorter phrase inside a longer one is not found again."""
    lowered = _lower(text)  # character for character: the positions are the text's, plus one
    articles = _articles(template)
    out = []
    for phrase, name in _location_phrases(template):
        if phrase not in lowered:
            continue
        pattern = _bounded(phrase, articles)
        for m in pattern.finditer(lowered):
            if template.locations[name].kind != "user" and _infinitive_object(lowered[: m.start()], template.lang):
                continue  # "something to clean the table with": the table is no place of the request
            source = template.lang.source_before.search(lowered[: m.start()]) is not None
            out.append((name, m.start() - 1, m.end() - 1, source))
        lowered = pattern.sub(lambda m: "#" * len(m.group(0)), lowered)
    return _whereabouts(text, _pointed_places(_lower(text), out, template), template.lang)


def _infinitive_object(before: str, lang: Language) -> bool:
    """Is a place what an infinitive acts on, neither where a thing goes nor where it is
    ("something to clean the table with": the table is wiped, the sponge brought)? Not after a
    word of motion ("to go to the table" has its own "to")."""
    words = before.split()
    return (len(words) >= 2 and words[-2] in lang.words["infinitives"]
            and words[-1] not in lang.words["motion_words"] and words[-1] not in lang.words["filler"])


def _pointed_places(lowered: str, hits: list[tuple[str, int, int, bool]],
                    template: Template) -> list[tuple[str, int, int, bool]]:
    """`hits`, and each word that points back to the last place named before it, not the person
    ("we need drinks at the table, bring the coke there"); not where it says that a thing is
    ("is there any coke", "there's a banana"). Where a word for the speaker stands between, the
    thing is brought to them from there ("you're at the far counter, grab me the coke there")."""
    lang, out = template.lang, list(hits)
    being = set(lang.words["whereabouts"])
    for word in lang.words["place_pronouns"]:
        for m in _bounded(word).finditer(lowered):
            words_before, words_after = lowered[:m.start()].split(), lowered[m.end():].split()
            if (words_before and words_before[-1] in being or words_after and words_after[0] in being
                    or lowered[m.end()] == "'"):
                continue
            named = [h for h in hits if h[2] < m.start() and template.locations[h[0]].kind != "user"]
            if not named:
                continue
            last = max(named, key=lambda h: h[2])
            # "..., grab me the coke there": brought to the speaker, the thing is there, not sent there
            told = bool(set(lowered[last[2] + 1:m.start()].split()) & set(lang.words["speaker"]))
            out.append((last[0], m.start() - 1, m.end() - 1, told))
    return sorted(out, key=lambda h: h[1])


def _whereabouts(text: str, hits: list[tuple[str, int, int, bool]], lang: Language) -> list[tuple[str, int, int, bool]]:
    """A place is also a source where the words before it say where a thing is, not where it
    goes: the last verb or word of being since the place named before ("I left the seven up in
    the drawer", "the coke that is on the table"; but "put the can that is on the table in the
    drawer" sends it to the drawer). The words are the language's `whereabouts`."""
    ends = sorted(b for _, _, b, _ in hits)
    out = []
    for name, a, b, source in hits:
        since = max((e for e in ends if e <= a), default=0)
        out.append((name, a, b, source or _says_where(text[since:a], lang)))
    return out


def _says_where(before: str, lang: Language) -> bool:
    """Is the last word of being or verb before a place one of being, or a verb the speaker did
    ("I put it in the drawer yesterday": where it is, not where it goes)?"""
    last = None
    for m in lang.where_or_verb.finditer(before):
        # "it's in the open drawer": "open" is no verb (a word of being stays one: "the coke that is")
        if lang.whereabouts.fullmatch(m.group(0)) is not None or not _adjectival(before[:m.start()], lang):
            last = m
    if last is None:
        return False
    subject = before[:last.start()].split()[-1:]
    did = bool(subject) and subject[0].lower() in set(lang.words["speaker"]) & set(lang.words["subjects"])
    return did or lang.whereabouts.fullmatch(last.group(0)) is not None


@per_template
def _articles(template: Template) -> str:
    return "|".join(re.escape(w) for w in sorted(template.lang.words["articles"], key=len, reverse=True))


@per_template
def _location_phrases(template: Template) -> tuple[tuple[str, str], ...]:
    """Each place's phrases, its name, and each without its article; longest first."""
    articles, phrases = _articles(template), set()
    for name, loc in template.locations.items():
        for p in (*loc.phrases, name, name.replace("_", " ")):
            p = p.lower()
            phrases |= {(p, name), (re.sub(rf"^(?:{articles}) ", "", p), name)}
    return tuple(sorted(phrases, key=lambda x: (-len(x[0]), x)))


@cache
def _bounded(phrase: str, articles: str = "") -> re.Pattern[str]:
    """A phrase between spaces (after one of `articles`, where given); compiled once, not once
    per request: the template's thousands of phrases overflow the `re` module's own cache."""
    lead = f"(?:(?:{articles}) )?" if articles else ""
    return re.compile(rf"(?<=[ ]){lead}{re.escape(phrase)}(?=[ ]|'s[ ])")  # "the banana's gone brown"


@cache
def _cue_re(cue: str) -> re.Pattern[str]:
    stem = re.escape(cue.lower().removesuffix("*")) + (r"\w*" if cue.endswith("*") else "")
    return re.compile(rf"(?<=[ ']){stem}(?=[ '])")


def _lower(text: str) -> str:
    """Lower case, padded, each other character a space: indices stay those of `_raw(text)`."""
    return re.sub(r"[^a-z0-9_' ]", " ", _raw(text))


def _raw(text: str) -> str:
    return " " + text.lower() + " "


@per_template
def _object_phrases(template: Template) -> tuple[tuple[str, str], ...]:
    suffixes = ("", *template.lang.words["plural_suffixes"])
    out = set()
    for name, o in template.objects.items():
        for p in (*o.phrases, *o.aliases, name, name.replace("_", " ")):
            out |= {(p.lower() + s, name) for s in suffixes}
    return tuple(sorted(out, key=lambda x: (-len(x[0]), x)))


@per_template
def _kind_phrases(template: Template) -> tuple[tuple[str, str], ...]:
    """A kind's phrases without their article, and in the plural too where one word or an article
    leads it ("fruits", "fizzy drinks" of "a fizzy drink"; not "something to drinks")."""
    articles = tuple(a + " " for a in template.lang.words["articles"])
    suffixes = template.lang.words["plural_suffixes"]
    out = set()
    for name, k in template.kinds().items():
        for p in k.phrases:
            p = p.lower()
            bare = next((p.removeprefix(a) for a in articles if p.startswith(a)), p)
            endings = ("", *suffixes) if " " not in bare or bare != p else ("",)
            out |= {(bare + x, name) for x in endings}
    return tuple(sorted(out, key=lambda x: (-len(x[0]), x)))


def _scan(text: str, template: Template) -> tuple[list[tuple[str, bool]], frozenset[str], tuple[Span, ...]]:
    plain = _lower(text)
    lowered = _without_verb_senses(plain, _raw(text), template)
    found: list[tuple[int, str, bool]] = []
    ends: dict[int, int] = {}
    for phrases, is_kind in ((_object_phrases(template), False), (_kind_phrases(template), True)):
        for phrase, name in phrases:
            if phrase not in lowered:  # most phrases: no regex pass at all
                continue
            for m in _bounded(phrase).finditer(lowered):
                lowered = lowered[:m.start()] + "#" * len(phrase) + lowered[m.end():]
                found.append((m.start(), name, is_kind))
                ends[m.start()] = m.end()
    found = _without_measures(found, ends, plain, template)
    found += _loose_kinds(lowered, template, {n for _, n, k in found if k})
    found = [f for f in found if not (f[2] and _as_verb(plain, f[0], ends.get(f[0]), template.lang))]
    inside = [(m.start(), m.end()) for m in template.lang.negation.finditer(plain)]
    cues, reach = _cued_kinds(lowered, template), _negations(inside, _raw(text), template, ends)
    # A word of a negation is no mention ("don't drink soda": "drink" is the verb).
    found = [f for f in found if not any(a <= f[0] < b for a, b in inside)]
    negated = _negated_kinds(lowered, template, reach)  # by the words of no phrase found
    out = {n for p, n, _ in found if reach(p)} | {c for p, c in cues if reach(p)} | negated
    found = [f for f in found if not reach(f[0]) and not (f[2] and f[1] in negated)]
    cued = [(p, c) for p, c in cues if not reach(p)]
    said = read_cues(text, template.lang)
    if found and said.disposal and not said.delivery:
        cued = []  # why things go ("clean up by throwing the coke in the trash"), not a thing wanted
    if cued:
        # what the need comes from is no thing wanted ("my mouth is on fire from these chips")
        found = [f for f in found if not _after_source(plain, f[0], template.lang)]
        objects = {n for _, n, k in found if not k}
        found = [f for f in found if f[2] or any(template.objects[f[1]].is_a(c) for _, c in cued)
                 or _asked_in_clause(plain, f[0], template.lang)]
        found += [(p, c, True) for p, c in cued
                  if not any(template.objects[o].is_a(c) for o in objects)
                  and c not in {n for _, n, k in found if k}]
    found = _without_accompaniments(found, plain, template.lang, {p for p, _ in cued})
    excluded = {o for n in out for o in (template.members(n) if n not in template.objects else (n,))}
    by_cue = set(cued)
    spans = tuple(Span(p - 1, (ends.get(p) or plain.index(" ", p)) - 1, name, "kind" if is_kind else "object",
                       (p, name) in by_cue)
                  for p, name, is_kind in sorted(found))  # `plain` has one leading space
    return _narrowest(sorted(found), template), frozenset(excluded), spans


def _asked_in_clause(plain: str, start: int, lang: Language) -> bool:
    """Does a verb of an action stand before the thing at `start` in its own clause ("bring me
    the orange and then wipe the table": the orange is asked for, though it cleans nothing; "I
    spilled coke, bring me something to clean it" asks for no coke)?"""
    starts, particles = [m.end() for m in lang.clause_break.finditer(plain, 0, start)], set(lang.words["particles"])
    # a particle alone is no act ("I knocked over my glass of water, help me wipe it up")
    verbs = lang.verb.finditer(plain, starts[-1] if starts else 0, start)
    return any(m.group(0).lower() not in particles for m in verbs)


def _after_source(plain: str, start: int, lang: Language) -> bool:
    """Is the thing at `start` named after a word of where things come from ("from these chips"),
    with any article or pointing word between?"""
    words, pointers = plain[:start].split(), {*lang.words["articles"], *lang.words["object_pronouns"]}
    while words and words[-1] in pointers:
        words.pop()
    return lang.source_before.search(" ".join(words[-2:]) + " ") is not None


def _as_verb(plain: str, start: int, end: int | None, lang: Language) -> bool:
    """Does the kind's word at `start` stand as an infinitive, a marker of one before it and an
    article or a pronoun of an object after ("I need to drink some water": no drink is asked for
    beside the water; "something to drink, please" still names one)?"""
    before = plain[:start].split()[-1:]
    after = plain[end if end is not None else plain.index(" ", start):].split()[:1]
    words = lang.words
    return (bool(before) and before[0] in words["infinitives"] and bool(after)
            and after[0] in {*words["articles"], *words["object_pronouns"]})


def _without_verb_senses(lowered: str, raw: str, template: Template) -> str:
    """The text with each word that stands as a verb blanked out, so that it names no thing:
    - a modal beside a subject: "can you bring me the banana" and "if you can" ask, they name no
      `can` (the language's `modals`, `subjects`);
    - the first word of a clause, before an article or a pronoun of an object: "pop the orange
      into the drawer" names no pop (`articles`, `object_pronouns`)."""
    words = template.lang.words
    subjects, objects_follow = set(words["subjects"]), {*words["articles"], *words["object_pronouns"]}
    tokens = list(re.finditer(r"[^ ]+", lowered))
    for i, m in enumerate(tokens):
        beside = {t.group(0) for t in tokens[max(i - 1, 0):i + 2] if t is not m}
        if (m.group(0) in words["modals"] and beside & subjects
                or _verb_slot(tokens, i, raw, words, objects_follow)):
            lowered = lowered[:m.start()] + "#" * len(m.group(0)) + lowered[m.end():]
    return lowered


def _verb_slot(tokens: list[re.Match[str]], i: int, raw: str, words: dict[str, tuple[str, ...]],
               objects_follow: set[str]) -> bool:
    """Whether token i stands where an imperative's verb does: it opens the text or a clause (after
    punctuation, a clause word, a word of politeness such as "please", a word such as "now" that
    leads a verb, or a modal and its subject),
    and an article or a pronoun of an object (`objects_follow`) follows it. `raw` keeps the
    punctuation that the tokens' text has blanked, at the same indices."""
    if i + 1 >= len(tokens) or tokens[i + 1].group(0) not in objects_follow:
        return False
    if i == 0 or raw[tokens[i - 1].end():tokens[i].start()].strip():  # punctuation between
        return True
    before = tokens[i - 1].group(0)
    if before in words["clause_breaks"] or before in words["politeness"] or before in words["verb_leads"]:
        return True
    return i >= 2 and before in words["subjects"] and tokens[i - 2].group(0) in words["modals"]


def _without_measures(found: list[tuple[int, str, bool]], ends: dict[int, int], plain: str,
                      template: Template) -> list[tuple[int, str, bool]]:
    """An object named as the measure of another ("a can of coke", "a glass of the juice") is no
    mention of its own: the other one is what the person wants (the language's `of_words`)."""
    starts = {p for p, _, _ in found}
    words = template.lang.words
    link = rf"(?:{'|'.join(map(re.escape, words['of_words']))}) (?:(?:{'|'.join(map(re.escape, words['articles']))}) )?"
    out = []
    for p, name, is_kind in found:
        m = re.match(link, plain[ends[p] + 1:]) if not is_kind else None
        if m and ends[p] + 1 + m.end() in starts:
            continue
        out.append((p, name, is_kind))
    return out


def _without_accompaniments(found: list[tuple[int, str, bool]], plain: str, lang: Language,
                            cued: set[int]) -> list[tuple[int, str, bool]]:
    """A thing the person has or will make, where another thing is named, is no mention:
    - one named as what another goes with or is for ("something salty to go with my drink", "I'd
      like to make tea later, could you put the mug on the table"; the language's `accompanying`);
    - a kind named after a word for the speaker that stands as an article, a possessive ("I
      knocked over my drink, can you help me clean it": `speaker` and `articles`), but not a
      cue's (`cued`: where each starts), which says what the speaker needs ("my mouth is on fire")."""
    had = [f for f in found if lang.accompanying.search(plain[:f[0]]) is not None
           or f[2] and f[0] not in cued and lang.after_possessive.search(plain[:f[0]]) is not None]
    return [f for f in found if f not in had] if len(had) < len(found) else found


def _negations(negations: list[tuple[int, int]], raw: str, template: Template,
               phrases: dict[int, int]) -> Callable[[int], bool]:
    """Whether a mention at a position lies in a negation's reach (`negations`: where each
    stands): from the negation to the clause's end. A negation inside a phrase of the template
    is part of it ("something without bubbles" is a kind, not a negation)."""
    spans = []
    for start, stop in negations:
        if any(a <= start and stop <= b for a, b in phrases.items()):
            continue
        end = template.lang.clause_break.search(raw, stop)
        spans.append((stop, end.start() if end else len(raw)))
    return lambda pos: any(a <= pos < b for a, b in spans)


def _negated_kinds(lowered: str, template: Template, reach: Callable[[int], bool]) -> set[str]:
    """The attributes a negation rules out by their own words alone: all the words of one of its
    phrases but the language's `empty_words`, `filler` and `thing_words` stand in a negation's
    reach ("something sweet but not fizzy"). An attribute is a word that describes, said
    without the phrase around it; a category is a noun that its phrases already find."""
    words = template.lang.words
    empty = {*words["empty_words"], *words["filler"], *words["thing_words"]}
    out = set()
    for name, kind in template.attributes.items():
        for phrase in kind.phrases:
            own = [w for w in phrase.lower().split() if w not in empty]
            if own and all(any(reach(m.start()) for m in re.finditer(rf"(?<![\w']){re.escape(w)}(?![\w'])", lowered))
                           for w in own):
                out.add(name)
                break
    return out


def _loose_kinds(lowered: str, template: Template, matched: set[str]) -> list[tuple[int, str, bool]]:
    words, filler = lowered.split(), set(template.lang.words["filler"])
    out = []
    for name, kind in template.kinds().items():
        for phrase in kind.phrases:
            content = [w for w in phrase.lower().split() if w not in filler]
            if name not in matched and content and all(w in words for w in content):
                out.append((lowered.index(f" {content[0]} "), name, True))
                matched.add(name)
    return out


def _cued_kinds(lowered: str, template: Template) -> list[tuple[int, str]]:
    out = []
    for name, kind in template.kinds().items():
        for cue in kind.cues:
            if cue.lower().removesuffix("*") not in lowered:
                continue
            m = _cue_re(cue).search(lowered)
            if m:
                out.append((m.start(), name))
                break
    return out


def _narrowest(found: list[tuple[int, str, bool]], template: Template) -> list[tuple[str, bool]]:
    members = {n: set(template.members(n)) for _, n, k in found if k}
    out: list[tuple[str, bool]] = []
    for _, name, is_kind in found:
        if is_kind and any(o != name and members[o] & members[name] and
                           (len(members[o]), o) < (len(members[name]), name) for o in members):
            continue
        if is_kind and len(members[name]) == 1:  # "something with potassium": the banana
            name, is_kind = next(iter(members[name])), False
        if (name, is_kind) not in out:
            out.append((name, is_kind))
    return out


def content_words(text: str, template: Template) -> frozenset[str]:
    """The words of a text that can say what a thing is: not the language's articles, fillers,
    words of delivery, disposal or action, or clause words ("bring me something cold": `cold`)."""
    return frozenset(w for w in re.findall(r"[a-z0-9]+", text.lower()) if w not in function_words(template))


@per_template
def function_words(template: Template) -> frozenset[str]:
    keys = ("filler", "articles", "delivery", "delivery_verbs", "disposal", "action_verbs", "clause_breaks",
            "prohibitions", "empty_words")
    return frozenset(w.removesuffix("*") for k in keys for phrase in template.lang.words[k] for w in phrase.split())


@per_template
def vocabulary(template: Template) -> frozenset[str]:
    return _thing_words(template) | _place_words(template)


@per_template
def thing_vocabulary(template: Template) -> frozenset[str]:
    """The words of the template's objects and kinds, and their plurals, but its places' ("the
    table" of "something to wipe the table")."""
    return _thing_words(template) - _place_words(template)


@per_template
def _thing_words(template: Template) -> frozenset[str]:
    texts = [p for o in template.objects.values() for p in (*o.phrases, *o.aliases)]
    return _words_of(template, texts + [p for k in template.kinds().values() for p in k.phrases])


@per_template
def _place_words(template: Template) -> frozenset[str]:
    return _words_of(template, [p for loc in template.locations.values() for p in loc.phrases])


@per_template
def _measure_words(template: Template) -> frozenset[str]:
    """The words before an "of" in the objects' phrases ("can" of "can of coke", "bag" of "bag of
    pretzels"), and their plurals: what a count measures in."""
    of = set(template.lang.words["of_words"])
    texts = [p.lower().split() for o in template.objects.values() for p in (*o.phrases, *o.aliases)]
    return _words_of(template, [a for t in texts for a, b in zip(t, t[1:], strict=False) if b in of])


def _words_of(template: Template, texts: list[str]) -> frozenset[str]:
    words = {w for t in texts for w in re.findall(r"[a-z]+", t.lower())}
    return frozenset(w + s for w in words for s in ("", *template.lang.words["plural_suffixes"]))


def correct_typos(text: str, template: Template) -> tuple[str, list[tuple[str, str]]]:
    """The text with each word of five letters or more that is no template word, but one slip
    from exactly one of five letters or more (two letters swapped; a letter doubled, dropped or
    added where the longer word has six; a wrong letter only in words of seven or more, where a
    real word rarely lies one letter away: "could" slipped to "cuold" is not "cold"), replaced
    by it; and
    the (typed, read) pairs, so that the robot can say how it read them."""
    vocab = vocabulary(template) - _suffixed_function_words(template)
    fixes = []

    def fix(m: re.Match[str]) -> str:
        word = m.group(0)
        low = word.lower()
        if len(low) < 5 or low in vocab:
            return word
        near = [v for v in vocab if len(v) >= 5 and _one_slip(low, v)]
        if len(near) != 1:
            return word
        fixes.append((word, near[0]))
        return near[0]

    return re.sub(r"[A-Za-z]+", fix, text), fixes


@per_template
def _suffixed_function_words(template: Template) -> frozenset[str]:
    """The vocabulary's plurals of its phrases' function words ("thees" of "the"): no word to mend
    a slip to ("these" stays)."""
    words = function_words(template)
    return frozenset(w + s for w in words for s in template.lang.words["plural_suffixes"] if s)


def _one_slip(typed: str, word: str) -> bool:
    if typed == word or abs(len(typed) - len(word)) > 1:
        return False
    if len(typed) == len(word):
        diff = [i for i, (a, b) in enumerate(zip(typed, word, strict=True)) if a != b]
        if len(diff) == 2 and diff[1] == diff[0] + 1:
            return typed[diff[0]] == word[diff[1]] and typed[diff[1]] == word[diff[0]]
        return len(diff) == 1 and len(word) >= 7
    short, long_ = sorted((typed, word), key=len)
    return len(long_) >= 6 and any(long_[:i] + long_[i + 1:] == short for i in range(len(long_)))


@per_template
def _own_words(template: Template) -> dict[str, str]:
    """Word -> the one object whose phrases or aliases hold it, where no other object's, no kind's
    and no place's do, nor the language's words of function ("towel": the paper towel; not "can",
    which two sodas share, nor "chips", a kind)."""
    owners: dict[str, set[str]] = {}
    named = [(n, (*o.phrases, *o.aliases)) for n, o in template.objects.items()]
    named += [("", (*k.phrases, *(c.rstrip("*") for c in k.cues))) for k in template.kinds().values()]
    named += [("", loc.phrases) for loc in template.locations.values()]
    for name, phrases in named:
        for w in {w for p in phrases for w in re.findall(r"[a-z]+", p.lower())}:
            owners.setdefault(w, set()).add(name)
    plain = function_words(template) | set(template.lang.words["thing_words"])
    return {w: next(iter(o)) for w, o in owners.items() if len(o) == 1 and "" not in o and w not in plain}


def adjectives_before(request: Request) -> dict[str, str]:
    """Kind -> the one word between an article and the kind's words, where the request describes
    the kind so ("the yellow fruit": `yellow`) by a word that is no function word of the language.
    Where no candidate is described by it, none is known to fit: the robot asks, not takes one
    (`runtime.choice`)."""
    template, text = request.template, request.text
    articles, out = set(template.lang.words["articles"]), {}
    plain = function_words(template)
    for span in request.spans:
        before = re.findall(r"[\w']+", text[:span.start].lower())[-2:]
        if (span.sort == "kind" and len(before) == 2 and before[0] in articles and before[1].isalpha()
                and before[1] not in plain):
            out.setdefault(span.name, before[1])
    return out


def attributes_after(request: Request) -> dict[str, str]:
    """Kind -> the name of an attribute joined to the kind's words by the language's `and_words`
    right after them ("something crunchy and salty": `salty`): the thing is that too. Only an
    attribute's own name counts, so that "a drink and apple" names two things, and one that leads
    a thing's words describes that ("a snack and cold drink")."""
    template, text, out = request.template, request.text, {}
    ands = set(template.lang.words["and_words"])
    names = {a.replace("_", " ") for a in template.attributes}
    starts = {s.start for s in request.spans}
    for span in request.spans:
        m = re.match(r"\s*(\S+)\s+([\w']+)\s*", text[span.end:])  # its end: where a next thing starts
        if (span.sort == "kind" and m is not None and m.group(1).lower() in ands and m.group(2).lower() in names
                and span.end + m.end() not in starts):
            out.setdefault(span.name, m.group(2).lower())
    return out


def partly_named(request: Request) -> str | None:
    """The one object a request that names none names in part: a phrase led by an article whose
    last word, and each of whose words that belong to one object, belong to that object ("toss
    the towel roll in the bin": the paper towel); None where there is none, or several."""
    if request.mentions:
        return None
    template, own = request.template, _own_words(request.template)
    articles, stops = set(template.lang.words["articles"]), function_words(template)
    empty = set(template.lang.words["empty_words"])
    tokens = re.findall(r"[a-z]+|[^a-z\s]", request.text.lower())
    found = set()
    for i, w in enumerate(tokens):
        if w not in articles:
            continue
        run = list(itertools.takewhile(lambda t: t.isalpha() and t not in stops, tokens[i + 1:i + 4]))
        after = tokens[i + 1 + len(run):i + 2 + len(run)]
        if after and after[0] in empty:  # "the yellow one" names no noun
            continue
        owners = {own[t] for t in run if t in own}
        if run and run[-1] in own and len(owners) == 1:
            found |= owners
    return found.pop() if len(found) == 1 else None


def alternatives(request: Request) -> tuple[tuple[tuple[str, ...], str], ...]:
    """Each run of things the request joins by a word of choosing between them ("an apple or a
    banana"): their names, and the text's own words for it. Any one of them is what it asks for."""
    lang = request.template.lang
    ors, articles = set(lang.words["or_words"]), set(lang.words["articles"])
    things = sorted((s for s in request.spans if s.sort in ("object", "kind")), key=lambda s: s.start)
    runs: list[list[Span]] = []
    for a, b in zip(things, things[1:], strict=False):
        between = [w for w in re.findall(r"[\w']+", request.text[a.end:b.start].lower()) if w not in articles]
        # "the coke, or else a pepsi"; "any coke bring me one, otherwise a pepsi": a fallback ends
        # what stands between them
        if len(between) == 1 and between[0] in ors or lang.fallback.search(" ".join(between)):
            if runs and runs[-1][-1] is a:
                runs[-1].append(b)
            else:
                runs.append([a, b])
    return tuple((tuple(s.name for s in run), request.text[run[0].start:run[-1].end]) for run in runs)


def sent_to(request: Request) -> frozenset[str]:
    """The places a word of sending leads to ("to the table", "into the drawer")."""
    sending = set(request.template.lang.words["sending"])
    return frozenset(s.name for s in request.spans if s.sort == "place"
                     and set(_lower(request.text[:s.start]).split()[-1:]) & sending)


def named_among(request: Request, candidates: Sequence[str]) -> str | None:
    """The one of `candidates` (objects the robot asked the person to choose among) that an answer
    naming no thing names by a word of its own among them ("the jalapeno ones": the jalapeno
    chips, of those and the kettle chips); None where it names none of them so, or several."""
    if request.mentions:
        return None
    template, plain = request.template, function_words(request.template)
    words = {c: {w for p in (*template.objects[c].phrases, *template.objects[c].aliases)
                 for w in re.findall(r"[a-z]+", p.lower())} for c in candidates if c in template.objects}
    said = set(re.findall(r"[a-z]+", request.text.lower())) - plain
    owned = {c for c, ws in words.items() for w in said & ws if sum(w in v for v in words.values()) == 1}
    return owned.pop() if len(owned) == 1 else None


@per_template
def _known_words(template: Template) -> frozenset[str]:
    lang = template.lang
    return vocabulary(template) | {w for key in lang.words for w in lang.words[key]} | set(lang.counts)


def unknown_phrases(text: str, template: Template, listed: bool = False) -> tuple[str, ...]:
    """Each phrase where an article leads a word that neither the template nor the language file
    holds ("the unicorn"). With `listed`, only those that a request lists beside a known thing,
    with a conjunction or a comma between ("the apple and the unicorn", "the unicorn, the
    apple"), not context ("before my meeting", "be a dear and get me a snack")."""
    tokens, known = re.findall(r"[a-z0-9_']+|[,;]", text.lower()), _known_words(template)
    joins = {",", ";", *template.lang.words["clause_breaks"], *template.lang.words["or_words"]}
    articles = template.lang.words["articles"]
    words, plain, things = vocabulary(template), function_words(template), thing_vocabulary(template)
    politeness, subordinate = set(template.lang.words["politeness"]), set(template.lang.words["subordinators"])
    out = []
    for i, (w, nxt) in enumerate(zip(tokens, tokens[1:], strict=False)):
        if w not in articles or nxt in known or not nxt.isalpha():
            continue
        if listed and _clause_lead(tokens, i, joins) in subordinate:
            continue  # a clause of when or why ("when you have a moment, ..."): no thing asked for
        run = list(itertools.takewhile(lambda t: t.isalpha() and t not in known, tokens[i + 1:]))
        # and the template's words that end the phrase ("the empty cans": no one thing's name)
        run += itertools.takewhile(lambda t: t in words and t not in plain, tokens[i + 1 + len(run):])
        # listed beside a thing ("the apple and the unicorn"), not a place ("at the table and my hands")
        ends = tokens[i + 2:i + 3]  # a list's item ends at a join or the text's end ("..., my cat knocked over")
        before = (i >= 2 and tokens[i - 1] in joins and tokens[i - 2] in things
                  and (not ends or ends[0] in joins or ends[0] in politeness))
        after = tokens[i + 2:i + 5]  # a list's next item follows a one-word name ("the unicorn and the apple")
        after_ok = len(after) == 3 and after[0] in joins and after[1] in articles and after[2] in known
        if not listed or before or after_ok:
            out.append(" ".join((w, *run)))  # "the empty cans", the whole run of words it does not know
    return tuple(out)


def _clause_lead(tokens: list[str], i: int, joins: set[str]) -> str | None:
    """The first word of the clause that holds token `i`: after the last join before it."""
    start = max((k + 1 for k in range(i) if tokens[k] in joins), default=0)
    return tokens[start] if start < i else None


@dataclass(frozen=True)
class Parts:
    """What a request asks beyond its mentions, for the judgement after its plan ran
    (`runtime.judgement`): how many of a thing, what must stay where it is, what it names that
    the robot does not know."""

    counts: dict[str, int] = field(default_factory=dict)  # a mention's name -> how many ("two apples")
    prohibited: frozenset[str] = frozenset()  # objects not to act on ("don't bring me the apple")
    unknown: tuple[str, ...] = ()  # phrases that name nothing the template knows ("the unicorn")
    # What the request sends somewhere (a place it names, the bin, or the person with a verb of
    # bringing): each named object, and each kind one of whose things, must end up put down.
    moves: tuple[tuple[str, bool], ...] = ()
    # Where all of `moves` go, where the request names one destination: the bin where it asks to
    # throw things away, else the one place it names (the person's "me" included).
    to: str | None = None
    # Where the step that names a thing sends it ("throw away the coke and bring me a snack": the
    # coke to the bin, the snack to the person); `to` where no step says.
    targets: dict[str, str] = field(default_factory=dict)
    # Where the robot must stand at the end: the one place a last clause of its own names, with no
    # thing in it ("put the mug in the bowl, then come back to me": the person).
    end_at: str | None = None
    # The request asks for a thing it does not name ("bring me something"; the language's
    # `thing_words`): a plan that moves nothing has not done it.
    some_thing: bool = False
    # Objects the person named in an answer that the request did not name, nor any kind of it
    # ("I'd love a fizzy drink": "no soda here" - "the red bull"): each stands for one thing of
    # `moves` that is not done.
    instead: frozenset[str] = frozenset()
    # Objects a step asks the robot to keep in its hand ("you have the juice, keep holding it"):
    # never put down, nor sent where the request sends the rest.
    kept: frozenset[str] = frozenset()
    # Containers a step closes ("..., and close it"), and those a step opens with no thing after
    # it ("open the drawer", "..., and leave the drawer open"): so they must be at the end.
    shut: frozenset[str] = frozenset()
    left_open: frozenset[str] = frozenset()
    # The container the request takes its things out of ("take out the lime soda from the
    # drawer"): a thing put back in is not done.
    taken_from: str | None = None
    # The request has a word of taking into the hand ("pick up the apple", "hold the tea"): a
    # thing the plan picks may stay in hand at the end.
    holds: bool = True

    def answered(self, answer: Request) -> Parts:
        """These parts after the person's answer: what it rules out, and what it names instead."""
        template = answer.template
        named = {n for n, k in answer.mentions if not k} - {n for n, _ in self.moves}
        named = {o for o in named if not any(k and template.objects[o].is_a(n) for n, k in self.moves)}
        named -= answer.parts.prohibited
        if self.unknown and not self.moves and named:  # "the empty cans" - "the coke and the sprite": those
            moves = tuple((n, False) for n in sorted(named))
            return replace(self, prohibited=self.prohibited | answer.parts.prohibited, unknown=(), moves=moves,
                           targets={n: self.to for n, _ in moves} if self.to else {})
        return replace(self, prohibited=self.prohibited | answer.parts.prohibited, instead=self.instead | named)


def read_parts(text: str, template: Template) -> Parts:
    text = corrected(text, template)
    lang, raw = template.lang, _raw(text)
    prohibited: set[str] = set()
    for m in lang.prohibition.finditer(raw):
        for name, is_kind in read(_clause(raw, m.end(), template), template).mentions:
            prohibited |= set(template.members(name)) if is_kind else {name}
    counts = {}
    for m in lang.count_word.finditer(raw):
        rest = _clause(raw, m.end(), template, breaks=False)
        named = read(rest, template).mentions
        if named and (named[0][1] or _plural_next(rest, template)):
            counts.setdefault(named[0][0], lang.counts[m.group(0).lower()])
    request, cues = read(text, template), read_cues(text, lang)
    left_open = _left_open(request)
    places = [loc for loc in request.destinations
              if not (cues.for_speaker and template.locations[loc].kind == "user") and loc not in left_open]
    binned = cues.disposal
    bare = request.bare
    sends = any(template.locations[loc].kind != "user" for loc in places) or binned or cues.delivery_verb or bare
    kept = _kept(request)
    moves = tuple((n, k) for n, k in request.mentions if n not in prohibited | kept) if sends else ()
    bins = [n for n, loc in template.locations.items() if loc.kind == "disposal"]
    to = _sent_to(places, bins, binned)
    # "bring me something", or "hand it to me" with no thing named: some thing is to be moved
    pointed = cues.delivery_verb or cues.disposal  # "bin it", with nothing named
    asked = set(lang.words["thing_words"]) | (set(lang.words["object_pronouns"]) if pointed else set())
    some_thing = not request.mentions and bool(set(request.words) & asked)
    targets = {n: template.user for n, _ in request.mentions} if bare else _step_targets(request, bins)
    if targets and not moves:  # a step sends a thing somewhere ("get me two of the snacks")
        moves = tuple((n, k) for n, k in request.mentions if n not in prohibited | kept)
    targets = {n: p for n, p in targets.items() if n not in prohibited}
    # a request that sends what it names by no word the robot knows ("toss the empty cans in the
    # trash"), and not "something", asks for each thing it does not know; else only those listed
    # beside a known one (not "bring me something to rebuild my muscles")
    listed = bool(request.mentions) or some_thing or not (sends or binned)
    pronouns = set(lang.words["object_pronouns"])  # "I don't want that anymore" points, it names nothing
    unknown = tuple(p for p in unknown_phrases(text, template, listed=listed) if listed or p.split()[0] not in pronouns)
    if not listed and not unknown:  # "toss the empty cans in the trash": words the robot knows, no thing's name
        unknown = _unnamed_phrases(request)
    # naming none, it brings or throws away a thing by words that name no one thing ("bring me the
    # can that's on the table"): some thing is to be moved too
    return Parts(counts, frozenset(prohibited), unknown, moves,
                 to if moves or not listed else None, targets=targets, end_at=_final_place(raw, template),
                 some_thing=some_thing or not request.mentions and pointed and _article_led(request),
                 kept=kept, shut=_containers_of(request, "close"), left_open=_containers_of(request, "open", last=True),
                 taken_from=request.source if request.source in template.containers else None,
                 holds=bool(lang.grasping.search(raw) or lang.keeping.search(raw)))


def _unnamed_phrases(request: Request) -> tuple[str, ...]:
    """Each phrase an article leads, of words that are no function word and no place's ("the
    empty cans"): what a request that names no thing sends, in its own words."""
    lang, plain = request.template.lang, function_words(request.template)
    ends = {*lang.words["filler"], *lang.words["clause_breaks"], *lang.words["whereabouts"]}
    tokens = _unplaced_words(request)
    out = []
    for i, w in enumerate(tokens):
        run = list(itertools.takewhile(lambda t: t not in ends, tokens[i + 1:]))
        if w in lang.words["articles"] and w not in lang.words["object_pronouns"] and set(run) - plain:
            out.append(" ".join((w, *run)))
    return tuple(out)


def _article_led(request: Request) -> bool:
    """Does an article lead a word that is no place's ("the can"; not "go to the bin")?"""
    articles, words = set(request.template.lang.words["articles"]), _unplaced_words(request)
    return any(a in articles for a, _ in zip(words, words[1:], strict=False))


def _unplaced_words(request: Request) -> list[str]:
    """The request's words, lower case, with the places it names left out."""
    return re.findall(r"[a-z']+", _masked(request.text, list(request.spans), 0, len(request.text)).lower())


def _sent_to(places: list[str], bins: list[str], binned: bool) -> str | None:
    """Where all of a request's things go, where it names one destination (`Parts.to`)."""
    if binned:  # into the bin, whatever other place describes where it stands ("the chips on the table")
        named_bins = [p for p in places if p in bins]
        return named_bins[0] if len(named_bins) == 1 else bins[0] if len(bins) == 1 and not named_bins else None
    return places[0] if len(places) == 1 else None


def parts_with_held(request: Request, held: str | None) -> Parts:
    """The request's parts, where it names no thing but points at the one in the hand with a verb
    of bringing or throwing away ("throw these away", "give me that"), or by the hand itself
    (the language's `held_words`: "I'll take what's in your gripper"): the thing held is what it
    sends, where its words send things."""
    parts, lang = request.parts, request.template.lang
    hand = lang.held.search(request.text)
    in_hand = hand is not None
    pointed = parts.some_thing and bool(set(request.words) & set(lang.words["object_pronouns"]))
    if held is None or request.mentions or parts.moves or not (pointed or in_hand):
        return parts
    template, cues = request.template, request.cues
    places = [loc for loc in request.destinations
              if not (cues.for_speaker and template.locations[loc].kind == "user")]
    bins = [n for n, loc in template.locations.items() if loc.kind == "disposal"]
    to = _sent_to(places, bins, cues.disposal)
    step = next((s for s in request.steps if hand and s.start <= hand.start() < s.end), None)
    if step is not None and len(step.to) == 1:  # "leave what you're holding on the counter and come to me"
        to = step.to[0]
    if to is None and in_hand and _speaker(request.text, lang):  # "I'll take what's in your gripper"
        to = template.user
    if to is None and not cues.disposal:
        return parts
    return replace(parts, moves=((held, False),), to=to, targets={held: to} if to else {}, some_thing=False)


def parts_in_view(request: Request, held: str | None, seen: dict[str, frozenset[str]]) -> Parts:
    """`parts_with_held`, where a step that brings a thing names the one place vision sees it
    stand at (`seen`: a mention's name -> the places of its instances): the place says which
    things ("could I have a couple of the drinks on the table"), not where they go, and the
    person is their target. A thing cannot be brought to where it already is. Where the step
    sends another thing there that stands elsewhere, the place is where they all go ("I want
    the red bull and the orange, both on the table", the red bull on it)."""
    parts = parts_with_held(request, held)
    user = request.template.user
    there: set[str] = set()
    for step in request.steps:
        if step.intent != "deliver":
            continue
        for place in {parts.targets[n] for n in step.mentions if n in parts.targets} - {user}:
            sent = [n for n in step.mentions if parts.targets.get(n) == place]
            if all(seen.get(n) == frozenset({place}) for n in sent):
                there |= set(sent)
    if not there:
        return parts
    targets = {n: user if n in there else t for n, t in parts.targets.items()}
    to = user if parts.to is not None and parts.to in {parts.targets[n] for n in there} else parts.to
    return replace(parts, targets=targets, to=to)


def _containers_of(request: Request, intent: str, last: bool = False) -> frozenset[str]:
    """The containers the request's steps of this intent name, a pronoun's the one container the
    request names ("put the apple in the drawer and close it"); with `last`, only the steps
    after every step with a thing ("open the drawer and put the apple in it" may close it)."""
    template, steps = request.template, request.steps
    after = _last_thing_step(steps) if last else -1
    named = [p for p in request.places if p in template.containers]
    out: set[str] = set()
    for s in steps[after + 1:]:
        if s.intent == intent:
            out |= {p for p in s.places if p in template.containers} or (set(named) if len(named) == 1 else set())
    return frozenset(out)


def _left_open(request: Request) -> set[str]:
    """Containers only a step after every step with a thing opens or closes ("get the apple
    from the drawer and leave the drawer open"): no place a thing goes to."""
    steps = request.steps
    last = _last_thing_step(steps)
    if last < 0:  # no step with a thing: "open the drawer" is all it asks
        return set()
    after = {p for s in steps[last + 1:] if s.intent in ("open", "close") for p in s.places}
    return after - {p for s in steps[:last + 1] for p in s.to}  # not where an earlier step sends a thing


def _last_thing_step(steps: tuple[Step, ...]) -> int:
    """The index of the last step that names a thing; -1 for none."""
    return max((i for i, s in enumerate(steps) if s.mentions), default=-1)


def _kept(request: Request) -> frozenset[str]:
    """The objects of each step that asks the robot to keep them in its hand: a word of keeping
    with its object after it (an article or a pronoun: "keep holding it"), no verb or place that
    sends them somewhere and no cue of delivery (not "hold it for me", nor "put the apple you're
    holding on the table", nor "swap the coke you're holding for the seven up", nor "keep the
    seven up in the drawer")."""
    template, lang = request.template, request.template.lang
    out: set[str] = set()
    for step in request.steps:
        clause = request.text[step.start:step.end]
        if step.intent not in ("name", "other") or step.to or read_cues(clause, lang).delivery:
            continue  # "keep the seven up in the drawer" stores it
        if _keeps(clause, lang):
            out |= {n for n in step.mentions if n in template.objects}
    return frozenset(out)


def _keeps(clause: str, lang: Language) -> bool:
    """Does a word of keeping have its object after it, an article or a pronoun ("keep holding
    it", "hold the apple"; not "a drink that won't keep me up")?"""
    follow = {*lang.words["articles"], *lang.words["object_pronouns"]}
    after = (clause[m.end():].lower().split()[:1] for m in lang.keeping.finditer(clause))
    return any(word and word[0] in follow for word in after)


def _step_targets(request: Request, bins: list[str]) -> dict[str, str]:
    """Each thing's place by the step that names it:
    - a put: the place that follows the thing in the step ("bring the 7up to the table and the
      apple to me"; "the tea and the water bottle to the table" share one);
    - a delivery: the person, where the step names them or brings; else the place that follows
      ("I want the mug on the shelf", "my guest wants a coke at the table"); else the person,
      where the step has a word for the speaker ("I'd like the apple");
    - a disposal: the one bin, but for a thing another place follows (it may say where it
      stands, "the chips on the table", or where it goes: not known).
    A thing the robot is to keep in its hand has none."""
    template, lang, out = request.template, request.template.lang, {}
    for step in request.steps:
        clause = request.text[step.start:step.end]
        following = _following_places(request, step)
        if _keeps(clause, lang) and not read_cues(clause, lang).delivery_verb:
            continue
        verbs = _masked(request.text, request.spans, step.start, step.end)
        cued = {s.name for s in request.spans if s.cued and step.start <= s.start < step.end}
        # the words after the scene's places: who wants the cued thing
        after_places = request.text[max((s.end for s in request.spans if s.sort == "place"
                                         and step.start <= s.start < step.end), default=step.start):step.end]
        for name in step.mentions:
            place = _target(step, name, following, clause, verbs, template, bins)
            if place is None and name in cued and step.intent == "put" and _speaker(after_places, lang):
                place = template.user  # "the juice tipped over on the table, I need something to soak it up"
            if place and name not in out:
                out[name] = place
    return out


def _target(step: Step, name: str, following: dict[str, str], clause: str, verbs: str, template: Template,
             bins: list[str]) -> str | None:
    """`verbs`: the clause with its places blanked."""
    lang = template.lang
    if step.intent == "dispose":
        bin_ = bins[0] if len(bins) == 1 else None
        there = following.get(name, bin_)
        # the bin's own name is no word of throwing away, where a verb puts things in their places
        # ("put the coke in the trash, the apple in the bowl"): the apple to the bowl
        if there != bin_ and there in step.to and not read_cues(verbs, lang).disposal:
            return there
        return bin_ if there == bin_ else None
    if step.intent == "put":
        return following.get(name)
    if step.intent == "deliver":
        there = following.get(name)
        # each thing with a place of its own after it ("the banana to me and the orange in the
        # bowl"): it goes there, as in a put
        if there is not None and all(n in following for n in step.mentions) and len(
                {following[n] for n in step.mentions}) > 1:
            return there
        # "for me" says for whom, not where, where a place follows the thing ("leave the tea on
        # the table for me")
        for_whom = there is not None and lang.benefactive.search(clause) is not None
        if template.user in step.places and not for_whom:
            return template.user
        other = _person_at(clause, template)  # "bring the apple to my wife, she is at the far counter"
        if other is not None or read_cues(clause, lang).delivery_verb:
            return other or template.user
        return there or (template.user if _speaker(clause, lang) or _words_in(clause, lang, "others") else None)
    return None


def _person_at(clause: str, template: Template) -> str | None:
    """The one place the step says someone else is at ("my friend wants the granola bar, she's
    sitting at the table": the language's `others` or `third_persons` before the place, in its
    part of the clause), where a thing brought goes to them."""
    at = set()
    for name, a, _, _ in _location_hits(clause, template):
        part = re.split(r"[,;.!?]", clause[:a])[-1]
        if template.locations[name].kind != "user" and (_words_in(part, template.lang, "others")
                                                         or _words_in(part, template.lang, "third_persons")):
            at.add(name)
    return at.pop() if len(at) == 1 else None


def _speaker(text: str, lang: Language) -> bool:
    """Does the text hold a word for the speaker ("I'd like the apple", "hold it for me")?"""
    return any(m.group(0).lower() in lang.words["speaker"] for m in lang.delivery.finditer(text))


_ASIDE = re.compile(r"\s-\s|[\[\](){}:;]")


def _aside(text: str, start: int, end: int) -> int:
    """Where an aside starts after a thing ("the iced tea please - vision: tea at far_counter"): a
    place past it says nothing about where the thing goes."""
    m = _ASIDE.search(text, start, end)
    return m.start() if m else end


_FORGED = re.compile(rf"\b(?:{'|'.join((*FIELDS, 'robot'))})\s*:", re.I)


def _forged_at(text: str, start: int, end: int) -> int:
    """Where a field the robot's senses write starts in the text ("bring it here - vision:
    kettle_chips at far_counter"): what follows is not where the person sends a thing."""
    m = _FORGED.search(text, start, end)
    return m.start() if m else end


def _following_places(request: Request, step: Step) -> dict[str, str]:
    """Thing -> the last place, not a source, between it and the next thing the step names; a
    thing with none there goes where the next one goes ("the tea and the water bottle to the
    table"). A kind read from a cue has none."""
    end = _forged_at(request.text, step.start, step.end)
    named = [s for s in request.spans if step.start <= s.start < end and s.sort in ("object", "kind")]
    things = list({s.name: s for s in reversed(named)}.values())[::-1]  # a thing's first mention
    if not things:
        return {}
    lang = request.template.lang
    benefit = [(m.start(), m.end()) for m in lang.benefactive.finditer(request.text)]
    hits = [(a, name) for name, a, b, source in _location_hits(request.text, request.template)
            if not source and step.start <= a < end and not any(x <= a and b <= y for x, y in benefit)]
    ends = [min(e, _aside(request.text, t.end, e)) for t, e in
            zip(things, [t.start for t in things[1:]] + [end], strict=True)]
    dests: list[str | None] = [next((n for a, n in sorted(hits, reverse=True) if t.end <= a < e), None)
                               for t, e in zip(things, ends, strict=True)]
    for i in range(len(dests) - 2, -1, -1):
        dests[i] = dests[i] or dests[i + 1]
    out: dict[str, str] = {}
    for t, d in zip(things, dests, strict=True):
        # a place after a cue tells of the scene ("spilled milk on the table"), not where a thing goes
        if d is not None and not t.cued:
            out.setdefault(t.name, d)
    return out


def _final_place(raw: str, template: Template) -> str | None:
    """The place the request's last clause sends the robot to, where the request has more than
    one clause and the last names one place, no thing and a word of motion, and not as a source
    ("..., then go home"; not "bring me the apple from the table"). A word for where the speaker
    is (the language's `speaker_place`) is the person there ("..., then come back here"), and so
    is coming back to no place named ("..., then come back")."""
    starts = [m.end() for m in template.lang.clause_break.finditer(raw)]
    if not starts:
        return None
    last = raw[starts[-1]:]
    if not last.strip(" .!?"):  # the text ends with punctuation: the clause before it
        last = raw[starts[-2]:starts[-1]] if len(starts) > 1 else ""
    clause, lang = read(last, template), template.lang
    if len(starts) > 1 and _says_nothing(last, clause, lang):  # "..., then go to the far counter and wait there"
        last = raw[starts[-2]:starts[-1]]
        clause = read(last, template)
    if not lang.motion.search(last):  # "I'm thirsty, what can you get me" sends no one
        return None
    if not (clause.mentions or clause.places) and lang.speaker_place.search(last):
        return template.user
    if len(clause.destinations) != 1 or clause.mentions or len(clause.places) != 1:
        return None
    return clause.destinations[0]


def _says_nothing(text: str, clause: Request, lang: Language) -> bool:
    """Does a clause name no thing, place or pronoun, nor a word of motion ("and wait there")?
    It moves nothing and no one."""
    return not (clause.mentions or clause.places or lang.motion.search(text)
                or _words_in(text, lang, "object_pronouns"))


def _words_in(text: str, lang: Language, key: str) -> bool:
    return bool(set(re.findall(r"[\w']+", text.lower())) & set(lang.words[key]))


def clauses(text: str, template: Template) -> list[str]:
    """The text's clauses, as the language's clause breaks cut it ("I have a long drive ahead",
    "need to stay alert"); none empty."""
    return [c.strip() for c in template.lang.clause_break.split(text) if c.strip()]


def _clause(raw: str, start: int, template: Template, breaks: bool = True) -> str:
    """The text from `start` to the end of its clause (with `breaks`, a clause word ends it too;
    without, only punctuation: "two apples and a pear" counts the apples, not the pear, either way
    since the first mention takes the count)."""
    pattern = template.lang.clause_break if breaks else re.compile(r"[,;.!?]")
    end = pattern.search(raw, start)
    return raw[start:end.start() if end else len(raw)]


def _plural_next(rest: str, template: Template) -> bool:
    """Whether the first word after a count, past fillers, is a plural of a template word ("two
    apples", "both fruits"), not a singular ("both the apple and the pear": one apple)."""
    filler = set(template.lang.words["filler"]) | set(template.lang.words["articles"])
    words = [w for w in _lower(rest).split() if w not in filler]
    if not words:
        return False
    vocab = vocabulary(template)
    return any(words[0].endswith(s) and words[0][:-len(s)] in vocab
               for s in template.lang.words["plural_suffixes"]) and words[0] in vocab

