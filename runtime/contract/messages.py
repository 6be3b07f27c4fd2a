"""The robot's messages to the person, one form per failure, and the classifier that reads the
category back; `reply_messages` is what a round may say."""

from __future__ import annotations

import re
import string
from dataclasses import dataclass
from functools import cache

from inteliplan.runtime.contract.grammar import Action
from inteliplan.runtime.contract.inputs import IDENT_RE, Instance, PromptInputs
from inteliplan.runtime.contract.rules import chosen_instances, closed_source, unreachable_objects
from inteliplan.runtime.language import Language, load_language
from inteliplan.runtime.template import Template

# ---------------------------------------------------------------------------------------------
# Messages to the person, worded by the language file, and the classifier that recovers the
# failure category from them
# ---------------------------------------------------------------------------------------------
FAILURE_CATEGORIES = ("vision", "feasibility", "ambiguous_reference", "ambiguous_task", "execution")


def msg_not_seen(lang: Language, obj: str) -> str:
    return lang.say("not_seen", obj=obj)


def msg_nothing_in_category(lang: Language, category: str) -> str:
    return lang.say("nothing_in_category", obj=category)


def msg_unreachable(lang: Language, obj: str) -> str:
    return lang.say("unreachable", obj=obj)


def msg_several(lang: Language, obj: str, instances: tuple[Instance, ...]) -> str:
    listed = lang.join([lang.say("several_item", name=i.name, side=i.side) for i in instances])
    return lang.say("several", count=len(instances), obj=obj, listed=listed)


def msg_candidates(lang: Language, names: tuple[str, ...]) -> str:
    return lang.say("candidates", listed=lang.join(list(names)))


def msg_unknown(lang: Language, phrase: str | None) -> str:
    """A request that names nothing the robot knows: it asks, and does not move."""
    return lang.say("unknown_phrase", phrase=phrase) if phrase else lang.say("unknown")


def msg_action_failed(lang: Language, action: Action, reason: str) -> str:
    return lang.say("action_failed", action=action.render(), reason=reason)


# Which message is which category, and the slot that names its objects. Checked in this order:
# the first match wins.
_CATEGORY_OF = (("not_seen", "vision", "obj"), ("nothing_in_category", "vision", "obj"),
                ("unreachable", "feasibility", "obj"), ("several", "ambiguous_reference", "obj"),
                ("candidates", "ambiguous_task", "listed"), ("action_failed", "execution", "action"),
                ("unknown_phrase", "unknown", None), ("unknown", "unknown", None))
# What each slot may hold in a message the classifier reads back.
_SLOT_RE = {"obj": r"[a-z0-9_]+", "count": r"\d+", "listed": r".+", "action": r"[a-z]+\([a-z0-9_, ]*\)",
            "reason": r".+", "phrase": r".+"}


@dataclass(frozen=True)
class FailureReport:
    category: str | None  # None when the message follows no known pattern
    objects: tuple[str, ...]


def classify_message(text: str, lang: Language) -> FailureReport:
    """Recover the failure category and the object(s) a robot message is about."""
    for category, pattern, slot in _classifiers(lang):
        m = pattern.match(text)
        if m:
            names = IDENT_RE.findall(m.group(slot)) if slot else []
            if category == "execution":
                names = names[1:]  # drop the skill name, keep its arguments
            # "I found the remote and the phone" names the same objects as "I found remote and phone"
            noise = _list_words(lang)
            return FailureReport(category, tuple(n for n in names if n not in noise))
    return FailureReport(None, ())


@cache
def _classifiers(lang: Language) -> tuple[tuple[str, re.Pattern[str], str | None], ...]:
    return tuple((category, _form_re(lang.messages[key]), slot) for key, category, slot in _CATEGORY_OF)


def _form_re(form: str) -> re.Pattern[str]:
    """A message form as the pattern of the messages it makes: the form's words, each slot
    holding what it may hold."""
    out = []
    for literal, name, _, _ in string.Formatter().parse(form):
        out.append(re.escape(literal))
        if name is not None:
            out.append(f"(?P<{name}>{_SLOT_RE[name]})")
    return re.compile("".join(out) + "$")


@cache
def _list_words(lang: Language) -> frozenset[str]:
    joins = lang.messages["list_separator"] + lang.messages["list_last"]
    return frozenset(lang.words["articles"]) | frozenset(IDENT_RE.findall(joins))


def reply_messages(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Every message the robot may send in this round: each form above, filled with what this
    round's inputs make true (an object vision did not see, one marked out of reach, the
    instances or candidates it lists). Constrained decoding writes only these, so a message is
    always one the classifier reads and never names what the inputs contradict. What the robot
    said in earlier rounds is left out: the person has answered it, and asking again word for
    word tells them nothing (no datagen reply repeats a message; what each rule fixed is in
    docs/decoding.md)."""
    lang = template.lang if template else load_language()
    out = [msg_unreachable(lang, name) for name in unreachable_objects(inputs)]
    chosen = chosen_instances(inputs, template)
    shut = template is not None and closed_source(inputs, template) is not None
    for s in inputs.vision:
        if s.name in chosen:
            continue  # the person has said which ("both", "any of them"): nothing to ask
        if shut and not s.instances:
            continue  # it may lie in the closed container the request names: the robot opens it
        if s.is_category and not s.instances:
            out.append(msg_nothing_in_category(lang, s.name))
        elif s.is_category and len(s.instances) > 1:
            out.append(msg_candidates(lang, tuple(i.name for i in s.instances)))
        elif not s.is_category and not s.instances:
            out.append(msg_not_seen(lang, s.name))
        elif not s.is_category and len(s.instances) > 1:
            out.append(msg_several(lang, s.name, s.instances))
    asked = {t.robot for t in inputs.history}
    return tuple(m for m in dict.fromkeys(out) if m not in asked)
