"""The robot's messages to the person, one form per failure, and the classifier that reads the
category back; `reply_messages` is what a round may say."""

from __future__ import annotations

import re
from dataclasses import dataclass

from inteliplan.runtime.contract.grammar import Action
from inteliplan.runtime.contract.inputs import IDENT_RE, Instance, PromptInputs
from inteliplan.runtime.contract.rules import chosen_instances, unreachable_objects
from inteliplan.runtime.template import Template

# ---------------------------------------------------------------------------------------------
# Messages to the person, and the classifier that recovers the failure category from them
# ---------------------------------------------------------------------------------------------
FAILURE_CATEGORIES = ("vision", "feasibility", "ambiguous_reference", "ambiguous_task", "execution")


def msg_not_seen(obj: str) -> str:
    return f"I cannot find the {obj}. Do you have any guidance, or should I search for it myself?"


def msg_nothing_in_category(category: str) -> str:
    return f"I cannot find any {category} here. Can you tell me where to look?"


def msg_unreachable(obj: str) -> str:
    return f"I found the {obj} but I cannot reach it. Any guidance?"


def msg_several(obj: str, instances: tuple[Instance, ...]) -> str:
    listed = _join_and([f"{i.name} on the {i.side}" for i in instances])
    return f"I see {len(instances)} of the {obj}: {listed}. Which one do you mean?"


def msg_candidates(names: tuple[str, ...]) -> str:
    return f"I found {_join_and(list(names))}. Which one would you like?"


def msg_unknown(phrase: str | None) -> str:
    """A request that names nothing the robot knows: it asks, and does not move."""
    if phrase:
        return f"I don't know what you mean by '{phrase}'. Which object or place do you mean?"
    return "I don't know what you want me to act on. Which object or place do you mean?"


def msg_action_failed(action: Action, reason: str) -> str:
    return f"The action {action.render()} failed: {reason}. How should I continue?"


def _join_and(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


_CLASSIFIERS = (
    ("vision", re.compile(r"^I cannot find the ([a-z0-9_]+)\.")),
    ("vision", re.compile(r"^I cannot find any ([a-z0-9_]+) here\.")),
    ("feasibility", re.compile(r"^I found the ([a-z0-9_]+) but I cannot reach it\.")),
    ("ambiguous_reference", re.compile(r"^I see \d+ of the ([a-z0-9_]+): ")),
    ("ambiguous_task", re.compile(r"^I found (.+)\. Which one would you like\?$")),
    ("execution", re.compile(r"^The action ([a-z]+\([a-z0-9_, ]*\)) failed: ")),
    ("unknown", re.compile(r"^I don't know what (?:you mean by '.+'|you want me to act on)\.()")),
)


_LIST_WORDS = frozenset({"and", "the", "a", "an"})


@dataclass(frozen=True)
class FailureReport:
    category: str | None  # None when the message follows no known pattern
    objects: tuple[str, ...]


def classify_message(text: str) -> FailureReport:
    """Recover the failure category and the object(s) a robot message is about."""
    for category, pattern in _CLASSIFIERS:
        m = pattern.match(text)
        if m:
            names = IDENT_RE.findall(m.group(1))
            if category == "execution":
                names = names[1:]  # drop the skill name, keep its arguments
            # "I found the remote and the phone" names the same objects as "I found remote and phone"
            return FailureReport(category, tuple(n for n in names if n not in _LIST_WORDS))
    return FailureReport(None, ())


def reply_messages(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Every message the robot may send in this round: each form above, filled with what this
    round's inputs make true (an object vision did not see, one marked out of reach, the
    instances or candidates it lists). Constrained decoding writes only these, so a message is
    always one the classifier reads and never names what the inputs contradict. What the robot
    said in earlier rounds is left out: the person has answered it, and asking again word for
    word tells them nothing (no datagen reply repeats a message; what each rule fixed is in
    docs/decoding.md)."""
    out = [msg_unreachable(name) for name in unreachable_objects(inputs)]
    chosen = chosen_instances(inputs, template)
    for s in inputs.vision:
        if s.name in chosen:
            continue  # the person has said which ("both", "any of them"): nothing to ask
        if s.is_category and not s.instances:
            out.append(msg_nothing_in_category(s.name))
        elif s.is_category and len(s.instances) > 1:
            out.append(msg_candidates(tuple(i.name for i in s.instances)))
        elif not s.is_category and not s.instances:
            out.append(msg_not_seen(s.name))
        elif not s.is_category and len(s.instances) > 1:
            out.append(msg_several(s.name, s.instances))
    asked = {t.robot for t in inputs.history}
    return tuple(m for m in dict.fromkeys(out) if m not in asked)
