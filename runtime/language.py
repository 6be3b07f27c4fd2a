"""The words the runtime reads a request by, from `robot_templates/lang/<code>.json`.

A cue ("bring" makes the person a destination, "throw" the bin) is data: a new language, or a
word a list lacks, is an edit of that file, not of the code. The lists are compiled to regular
expressions once per language. A word ending in `*` also matches its longer forms ("bring*":
"brings", "bringing").
"""

from __future__ import annotations

import json
import re
import string
from dataclasses import dataclass
from functools import cache, cached_property
from importlib import resources
from pathlib import Path
from typing import Any

from inteliplan.runtime.errors import TemplateError

_LISTS = ("delivery", "delivery_verbs", "disposal", "sides", "side_before", "side_after", "source_before", "stop",
          "filler", "mass_nouns", "plural_suffixes", "any_choice", "all_of", "articles", "negation",
          "clause_breaks", "prohibitions", "action_verbs", "empty_words", "speaker",
          "modals", "subjects", "of_words", "or_words", "motion_words", "speaker_place", "thing_words",
          "opening", "closing", "choice_answers", "other_answers", "whereabouts", "keeping",
          "object_pronouns", "all_idioms", "accompanying", "politeness", "benefactive", "bare_leads",
          "others", "third_persons", "held_words", "corrections", "fallbacks",
          "place_pronouns", "grasping", "verb_leads", "infinitives", "sending", "particles", "and_words",
          "subordinators")

# What the robot says, by key, and the slots each sentence must hold (the code fills them; the
# language file words them).
MESSAGES: dict[str, frozenset[str]] = {k: frozenset(v) for k, v in {
    "not_seen": {"obj"}, "nothing_in_category": {"obj"}, "unreachable": {"obj"},
    "several": {"count", "obj", "listed"}, "several_item": {"name", "side"}, "candidates": {"listed"},
    "unknown_phrase": {"phrase"}, "unknown": set(), "action_failed": {"action", "reason"},
    "not_executable": {"problem"}, "problem_unreachable": {"index", "action", "obj"},
    "problem": {"index", "action", "reason"}, "list_separator": set(), "list_last": set(),
    "the_thing": {"obj"}, "left": {"left"}, "left_separator": set(), "left_unknown": {"phrase"},
    "left_prohibited": {"obj"}, "left_count": {"obj", "got", "wanted"}, "left_not_placed": {"obj"},
    "left_not_at": {"place"}, "left_not_back": set(), "left_knocked": {"obj", "place"}, "left_kept": {"obj"},
    "left_carried": {"obj"}, "left_still_open": {"place"}, "left_still_closed": {"place"},
    "moved_nothing": set(), "prohibited": {"listed"},
    "chose": {"kind", "taken", "others"}, "guessed": {"text", "what"}, "mended": {"fixes"},
    "mended_item": {"typed", "read"}, "choice_answer": set(), "forged": {"text"}, "planner_failure": {"error"},
    "look_inside": {"place"}, "look_for": {"things", "place"},
}.items()}


@dataclass(frozen=True, eq=False)
class Language:
    code: str
    words: dict[str, tuple[str, ...]]
    counts: dict[str, int]
    messages: dict[str, str]

    def __post_init__(self):
        missing = [k for k in _LISTS if k not in self.words]
        if missing:
            raise TemplateError(f"lang/{self.code}.json", missing[0], "a list of words")
        for key, slots in MESSAGES.items():
            text = self.messages.get(key)
            if not isinstance(text, str) or message_slots(text) != slots:
                wanted = ", ".join("{" + s + "}" for s in sorted(slots)) or "no slot"
                raise TemplateError(f"lang/{self.code}.json", f"messages.{key}", f"a sentence with {wanted}")

    def say(self, key: str, **slots: object) -> str:
        """The sentence `key` of the language file, its slots filled."""
        return self.messages[key].format(**slots)

    def join(self, items: list[str]) -> str:
        """"a", "a and b", "a, b and c", in the language's words."""
        sep, last = self.messages["list_separator"], self.messages["list_last"]
        return items[0] if len(items) == 1 else sep.join(items[:-1]) + last + items[-1]

    def _words_re(self, *keys: str) -> re.Pattern[str]:
        return re.compile(rf"\b(?:{self._alternatives(*keys)})\b", re.I)

    def _alternatives(self, *keys: str) -> str:
        words = {w for key in keys for w in self.words[key]}
        return "|".join(re.escape(w[:-1]) + r"\w*" if w.endswith("*") else re.escape(w)
                        for w in sorted(words, key=lambda w: (-len(w), w)))

    @cached_property
    def delivery(self) -> re.Pattern[str]:
        return self._words_re("delivery")

    @cached_property
    def delivery_verb(self) -> re.Pattern[str]:
        return self._words_re("delivery_verbs")

    @cached_property
    def disposal(self) -> re.Pattern[str]:
        return self._words_re("disposal")

    @cached_property
    def any_choice(self) -> re.Pattern[str]:
        return self._words_re("any_choice")

    @cached_property
    def negation(self) -> re.Pattern[str]:
        return self._words_re("negation")

    @cached_property
    def clause_break(self) -> re.Pattern[str]:
        """Where a negation's reach ends: punctuation, a list's marker ("(b)", "2)"), or a word
        that starts another clause."""
        return re.compile(rf"[,;.!?]|\(?\b(?:\d{{1,2}}|[a-z])\)|\b(?:{self._alternatives('clause_breaks')})\b", re.I)

    @cached_property
    def prohibition(self) -> re.Pattern[str]:
        """"Don't bring", "never throw": a prohibition word, then a verb of an action."""
        return re.compile(rf"\b(?:{self._alternatives('prohibitions')})\s+(?:{self._alternatives('action_verbs')})\b",
                          re.I)

    @cached_property
    def count_word(self) -> re.Pattern[str]:
        return re.compile(rf"\b(?:{'|'.join(re.escape(w) for w in sorted(self.counts, key=len, reverse=True))})\b",
                          re.I)

    @cached_property
    def opening(self) -> re.Pattern[str]:
        return self._words_re("opening")

    @cached_property
    def closing(self) -> re.Pattern[str]:
        return self._words_re("closing")

    @cached_property
    def motion(self) -> re.Pattern[str]:
        return self._words_re("motion_words")

    @cached_property
    def verb(self) -> re.Pattern[str]:
        """A word that asks for an action or a motion: what starts a step of a request."""
        return self._words_re("action_verbs", "motion_words", "disposal", "delivery_verbs", "opening", "closing")

    @cached_property
    def whereabouts(self) -> re.Pattern[str]:
        """Words after which a place says where a thing is ("I left it in the drawer")."""
        return self._words_re("whereabouts")

    @cached_property
    def where_or_verb(self) -> re.Pattern[str]:
        """A word of being or a verb of an action: the last one before a place decides what it is."""
        return self._words_re("whereabouts", "action_verbs", "motion_words", "disposal", "delivery_verbs",
                              "opening", "closing")

    @cached_property
    def keeping(self) -> re.Pattern[str]:
        """Words that ask the robot to keep a thing in its own hand ("get it in your gripper")."""
        return self._words_re("keeping")

    @cached_property
    def grasping(self) -> re.Pattern[str]:
        """Verbs that take a thing into the hand and no further ("pick up the apple")."""
        return self._words_re("grasping")

    @cached_property
    def held(self) -> re.Pattern[str]:
        """Words for the robot's hand and what it holds ("what's in your gripper")."""
        return self._words_re("held_words")

    @cached_property
    def fallback(self) -> re.Pattern[str]:
        """A fallback that ends the words between two things ("the coke, or else a pepsi")."""
        return re.compile(rf"\b(?:{self._alternatives('fallbacks')})$", re.I)

    @cached_property
    def speaker_place(self) -> re.Pattern[str]:
        """Words for where the speaker is, or for coming back to them ("come back here"), as whole
        words ("here's" is none)."""
        return re.compile(rf"(?<![\w'])(?:{self._alternatives('speaker_place')})(?![\w'])", re.I)

    @cached_property
    def correction(self) -> re.Pattern[str]:
        """Words that take back the thing just named for the next one ("the apple, no wait, the
        banana"); a comma may stand between their words ("sorry, I mean")."""
        phrases = sorted(self.words["corrections"], key=lambda w: (-len(w), w))
        return re.compile(r"\b(?:" + "|".join(r"[\s,]+".join(map(re.escape, p.split())) for p in phrases) + r")\b",
                          re.I)

    @cached_property
    def all_of(self) -> re.Pattern[str]:
        return self._words_re("all_of")

    @cached_property
    def all_idiom(self) -> re.Pattern[str]:
        """Phrases whose word for "all" counts no things ("I've been running all morning")."""
        return self._words_re("all_idioms")

    @cached_property
    def benefactive(self) -> re.Pattern[str]:
        """For whom, not where: "leave the tea on the table for me"."""
        return self._words_re("benefactive")

    @cached_property
    def accompanying(self) -> re.Pattern[str]:
        """Words after which a thing is what the asked-for one goes with ("something salty to go
        with my drink"), not a thing asked for."""
        articles = self._alternatives("articles")
        return re.compile(rf"\b(?:{self._alternatives('accompanying')})\s+(?:(?:{articles})\s+)?$", re.I)

    @cached_property
    def after_possessive(self) -> re.Pattern[str]:
        """A text that ends on a word for the speaker that stands as an article ("... over my")."""
        possessives = sorted(set(self.words["speaker"]) & set(self.words["articles"]), key=len, reverse=True)
        return re.compile(rf"\b(?:{'|'.join(map(re.escape, possessives))})\s+$", re.I)

    @cached_property
    def side(self) -> re.Pattern[str]:
        sides = self._alternatives("sides")
        return re.compile(rf"\b(?:{self._alternatives('side_before')})\s+({sides})\b"
                          rf"|\b({sides})[- ](?:{self._alternatives('side_after')})\b", re.I)

    @cached_property
    def source_before(self) -> re.Pattern[str]:
        return re.compile(rf"(?:{self._alternatives('source_before')})\s+$", re.I)

    @cached_property
    def from_pronoun(self) -> re.Pattern[str]:
        """A thing taken from a place by a pronoun: "from it", "out of it"."""
        sources, pronouns = self._alternatives("source_before"), self._alternatives("object_pronouns")
        return re.compile(rf"\b(?:{sources})\s+(?:{pronouns})\b", re.I)

    @cached_property
    def stop(self) -> re.Pattern[str]:
        return re.compile(rf"^\s*(?:{self._alternatives('stop')})\s*[.!]*\s*$", re.I)


def message_slots(text: str) -> frozenset[str]:
    try:
        return frozenset(name for _, name, _, _ in string.Formatter().parse(text) if name is not None)
    except ValueError:  # an unmatched brace
        return frozenset({"}"})


def lang_root() -> Path:
    return Path(str(resources.files("inteliplan.robot_templates"))) / "lang"


@cache
def load_language(code: str = "en") -> Language:
    path = lang_root() / f"{code}.json"
    if not path.is_file():
        known = sorted(p.stem for p in lang_root().glob("*.json") if "_" not in p.stem)  # not en_phrases
        raise TemplateError(str(path), "language", f"a language file; known: {', '.join(known)}")
    try:
        raw: Any = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise TemplateError(str(path), f"line {e.lineno}", f"valid JSON ({e.msg})") from None
    if not isinstance(raw, dict):
        raise TemplateError(str(path), "", "a JSON object at the top level")
    words = {}
    for key in _LISTS:
        items = raw.get(key)
        if not isinstance(items, list) or not all(isinstance(w, str) and w for w in items):
            raise TemplateError(str(path), key, "a list of non-empty strings")
        words[key] = tuple(w.lower() for w in items)
    unknown = sorted(set(raw) - {*_LISTS, "counts", "language", "messages"})
    if unknown:
        raise TemplateError(str(path), unknown[0], f"one of the keys {', '.join(_LISTS)}, counts, messages")
    messages = raw.get("messages")
    if not isinstance(messages, dict):
        raise TemplateError(str(path), "messages", "an object of the robot's sentences by key")
    counts = raw.get("counts", {})
    if not isinstance(counts, dict) or not all(isinstance(v, int) and v > 1 for v in counts.values()):
        raise TemplateError(str(path), "counts", "an object of words to whole numbers above 1")
    return Language(code, words, {k.lower(): v for k, v in counts.items()}, messages)

