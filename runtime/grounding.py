"""What a request is about: the objects, categories and attributes it names, through the
template's words only (phrases, aliases, cues) and the language file's plural endings.

`extract_mentions` gives (name, is_category) pairs for vision to look for; an attribute counts as
a category ("something sweet": every object with `sweet` in its attributes). `correct_typos`
rewrites a word that is one slip away from a word of the template ("bananna", "dinning"), so that
the prompt and the place rules read what the person meant. Both are used by the runtime and by
datagen, so that training prompts carry the same mentions a real request gets.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from inteliplan.runtime.contract import Sighting, binned_for_speaker, mentioned_locations, msg_unknown
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import Template, per_template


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
    """A kind's phrases without their article, and a one-word one in the plural too ("fruits")."""
    articles = ("a ", "an ", "some ")
    suffixes = template.lang.words["plural_suffixes"]
    out = set()
    for name, k in template.kinds().items():
        for p in k.phrases:
            p = p.lower()
            bare = next((p.removeprefix(a) for a in articles if p.startswith(a)), p)
            endings = ("", *suffixes) if " " not in bare else ("",)
            out |= {(bare + x, name) for x in endings}
    return tuple(sorted(out, key=lambda x: (-len(x[0]), x)))


def extract_mentions(text: str, template: Template) -> list[tuple[str, bool]]:
    """Objects and kinds the text names, in the order it names them; longest phrase first, so
    "the coke can" is one mention. A kind none of whose phrases appears word for word counts
    where all of one phrase's content words do ("something to clean the table with"). A cue
    ("I'm parched") names its kind where the text names no object of it; the objects it then
    names that are not of a cued kind are context ("I spilled the juice"), not what to fetch.
    Of two kinds with members in common, the narrower stands ("a fizzy drink": soda). What a
    negation rules out ("anything but the chips") is no mention: see `ruled_out`."""
    return _scan(text, template)[0]


def read_request(text: str, template: Template) -> tuple[list[tuple[str, bool]], frozenset[str]]:
    """`extract_mentions` and `ruled_out` of one text, from one reading of it."""
    return _scan(text, template)


def ruled_out(text: str, template: Template) -> frozenset[str]:
    """The objects the text excludes: each object, kind or cue it names after one of the
    language file's negations, in the same clause ("a drink, but not a soda", "I don't drink
    soda, bring me something else", "something to eat without sugar"). Vision then leaves them
    out of the candidates of a kind (`without_ruled_out`)."""
    return _scan(text, template)[1]


def _scan(text: str, template: Template) -> tuple[list[tuple[str, bool]], frozenset[str]]:
    lowered = plain = _lower(text)
    found: list[tuple[int, str, bool]] = []
    ends: dict[int, int] = {}
    for phrases, is_kind in ((_object_phrases(template), False), (_kind_phrases(template), True)):
        for phrase, name in phrases:
            for m in re.finditer(rf"(?<=[ ]){re.escape(phrase)}(?=[ ])", lowered):
                lowered = lowered[:m.start()] + "#" * len(phrase) + lowered[m.end():]
                found.append((m.start(), name, is_kind))
                ends[m.start()] = m.end()
    found += _loose_kinds(lowered, template, {n for _, n, k in found if k})
    inside = [(m.start(), m.end()) for m in template.lang.negation.finditer(plain)]
    cues, reach = _cued_kinds(lowered, template), _negations(inside, _raw(text), template, ends)
    # A word of a negation is no mention ("don't drink soda": "drink" is the verb).
    found = [f for f in found if not any(a <= f[0] < b for a, b in inside)]
    out = {n for p, n, _ in found if reach(p)} | {c for p, c in cues if reach(p)}
    found = [f for f in found if not reach(f[0])]
    cued = [(p, c) for p, c in cues if not reach(p)]
    if cued:
        objects = {n for _, n, k in found if not k}
        found = [f for f in found if f[2] or any(template.objects[f[1]].is_a(c) for _, c in cued)]
        found += [(p, c, True) for p, c in cued
                  if not any(template.objects[o].is_a(c) for o in objects)
                  and c not in {n for _, n, k in found if k}]
    excluded = {o for n in out for o in (template.members(n) if n not in template.objects else (n,))}
    return _narrowest(sorted(found), template), frozenset(excluded)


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
            stem = re.escape(cue.lower().removesuffix("*")) + (r"\w*" if cue.endswith("*") else "")
            m = re.search(rf"(?<=[ ']){stem}(?=[ '])", lowered)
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
    return frozenset(w for w in re.findall(r"[a-z0-9]+", text.lower()) if w not in _function_words(template))


@per_template
def _function_words(template: Template) -> frozenset[str]:
    keys = ("filler", "articles", "delivery", "delivery_verbs", "disposal", "action_verbs", "clause_breaks",
            "prohibitions", "empty_words")
    return frozenset(w.removesuffix("*") for k in keys for phrase in template.lang.words[k] for w in phrase.split())


@per_template
def vocabulary(template: Template) -> frozenset[str]:
    texts = [p for o in template.objects.values() for p in (*o.phrases, *o.aliases)]
    texts += [p for k in template.kinds().values() for p in k.phrases]
    texts += [p for loc in template.locations.values() for p in loc.phrases]
    words = {w for t in texts for w in re.findall(r"[a-z]+", t.lower())}
    return frozenset(w + s for w in words for s in ("", *template.lang.words["plural_suffixes"]))


def correct_typos(text: str, template: Template) -> tuple[str, list[tuple[str, str]]]:
    """The text with each word of five letters or more that is no template word, but one slip
    from exactly one of five letters or more (two letters swapped; a letter doubled, dropped or
    added where the longer word has six; a wrong letter only in words of seven or more, where a
    real word rarely lies one letter away: "could" slipped to "cuold" is not "cold"), replaced
    by it; and
    the (typed, read) pairs, so that the robot can say how it read them."""
    vocab = vocabulary(template)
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


def unknown_request(text: str, template: Template, holding: str | None) -> str | None:
    """The robot's question where a task names nothing it knows: no object, kind or place of the
    template, no direction, nothing in the hand to act on. It names the phrase it does not know
    where an article leads one ("bring me the unicorn"); text with no word of the template or of
    the language file at all (another language, markup) gets the question without one."""
    places = [loc for loc in mentioned_locations(text, template) if template.locations[loc].kind != "user"]
    words = _lower(text).split()
    if holding or extract_mentions(text, template) or places or set(words) & set(template.directions):
        return None
    unknown = unknown_phrases(text, template)
    if unknown:
        return msg_unknown(unknown[0])
    if mentioned_locations(text, template):
        return None  # "come to me": the person is the place
    return msg_unknown(None) if not any(w in _known_words(template) for w in words) else None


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
    joins = {",", ";", *template.lang.words["clause_breaks"], "or"}
    articles = template.lang.words["articles"]
    out = []
    for i, (w, nxt) in enumerate(zip(tokens, tokens[1:], strict=False)):
        if w not in articles or nxt in known or not nxt.isalpha():
            continue
        before = i >= 2 and tokens[i - 1] in joins and tokens[i - 2] in known
        after = tokens[i + 2:i + 5]
        after_ok = len(after) == 3 and after[0] in joins and after[1] in articles and after[2] in known
        if not listed or before or after_ok:
            out.append(f"{w} {nxt}")
    return tuple(out)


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
    # Where the robot must stand at the end: the one place a last clause of its own names, with no
    # thing in it ("put the mug in the bowl, then come back to me": the person).
    end_at: str | None = None


def read_parts(text: str, template: Template) -> Parts:
    lang, raw = template.lang, _raw(text)
    prohibited: set[str] = set()
    for m in lang.prohibition.finditer(raw):
        for name, is_kind in extract_mentions(_clause(raw, m.end(), template), template):
            prohibited |= set(template.members(name)) if is_kind else {name}
    counts = {}
    for m in lang.count_word.finditer(raw):
        rest = _clause(raw, m.end(), template, breaks=False)
        named = extract_mentions(rest, template)
        if named and (named[0][1] or _plural_next(rest, template)):
            counts.setdefault(named[0][0], lang.counts[m.group(0).lower()])
    places = [loc for loc in mentioned_locations(text, template, sources=False)
              if not (binned_for_speaker(text, lang) and template.locations[loc].kind == "user")]
    binned = lang.disposal.search(text) is not None
    sends = (any(template.locations[loc].kind != "user" for loc in places) or binned
             or lang.delivery_verb.search(text) is not None)
    moves = tuple((n, k) for n, k in extract_mentions(text, template) if n not in prohibited) if sends else ()
    bins = [n for n, loc in template.locations.items() if loc.kind == "disposal"]
    if binned:  # into the bin, whatever other place describes where it stands ("the chips on the table")
        named_bins = [p for p in places if p in bins]
        to = named_bins[0] if len(named_bins) == 1 else bins[0] if len(bins) == 1 and not named_bins else None
    else:
        to = places[0] if len(places) == 1 else None
    return Parts(counts, frozenset(prohibited), unknown_phrases(text, template, listed=True), moves,
                 to if moves else None, _final_place(raw, template))


def _final_place(raw: str, template: Template) -> str | None:
    """The place the request's last clause sends the robot to, where the request has more than
    one clause and the last names one place and no thing, and not as a source ("..., then go
    home"; not "bring me the apple from the table")."""
    starts = [m.end() for m in template.lang.clause_break.finditer(raw)]
    if not starts:
        return None
    last = raw[starts[-1]:]
    if not last.strip(" .!?"):  # the text ends with punctuation: the clause before it
        last = raw[starts[-2]:starts[-1]] if len(starts) > 1 else ""
    places = mentioned_locations(last, template, sources=False)
    if len(places) != 1 or extract_mentions(last, template) or len(mentioned_locations(last, template)) != 1:
        return None
    return places[0]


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
