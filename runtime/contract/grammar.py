"""The reply: a plan of skill calls or a message; its parser and its check against a scene.
Pure text, no tokens: the token layer (`runtime/llm/constrained.py`) walks this grammar."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

from inteliplan.runtime.contract.inputs import IDENT_RE, REPLY_PREFIX
from inteliplan.runtime.errors import PlanValidationError, ReplyParseError
from inteliplan.runtime.template import Template


# ---------------------------------------------------------------------------------------------
# The reply: a plan or a message
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Action:
    skill: str
    args: tuple[str, ...]

    def render(self) -> str:
        return f"{self.skill}({', '.join(self.args)})"


@dataclass(frozen=True)
class Plan:
    actions: tuple[Action, ...]

    def render(self) -> str:
        return ", ".join(a.render() for a in self.actions)


@dataclass(frozen=True)
class Message:
    text: str

    def render(self) -> str:
        return self.text


Reply = Plan | Message


def render_reply(reply: Reply) -> str:
    return REPLY_PREFIX + reply.render()


def parse_reply(text: str) -> Reply:
    """Parse `<robot>: ...` into a Plan or a Message; the grammar lives only here.

    A plan starts with a lower-case skill name; a message starts with an upper-case letter.
    """
    if not text.startswith(REPLY_PREFIX):
        raise ReplyParseError(text, 0, repr(REPLY_PREFIX))
    body, pos = text[len(REPLY_PREFIX):], len(REPLY_PREFIX)
    if not body:
        raise ReplyParseError(text, pos, "a plan or a message")
    if body[0].isupper():
        if "\n" in body:
            raise ReplyParseError(text, pos + body.index("\n"), "a one-line message")
        return Message(body)
    return Plan(tuple(_parse_actions(text, pos)))


def _parse_actions(text: str, pos: int) -> list[Action]:
    actions = []
    while True:
        skill, pos = _expect_ident(text, pos, "a skill name")
        pos = _expect(text, pos, "(")
        args = []
        while True:
            arg, pos = _expect_ident(text, pos, "an argument name")
            args.append(arg)
            if text.startswith(", ", pos):
                pos += 2
                continue
            pos = _expect(text, pos, ")")
            break
        actions.append(Action(skill, tuple(args)))
        if pos == len(text):
            return actions
        pos = _expect(text, pos, ", ")


def _expect_ident(text: str, pos: int, what: str) -> tuple[str, int]:
    m = IDENT_RE.match(text, pos)
    if not m:
        raise ReplyParseError(text, pos, what)
    return m.group(0), m.end()


def _expect(text: str, pos: int, literal: str) -> int:
    if not text.startswith(literal, pos):
        raise ReplyParseError(text, pos, repr(literal))
    return pos + len(literal)


# ---------------------------------------------------------------------------------------------
# Validation against a scene
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Vocabulary:
    """The names a plan may use in one scene, by argument kind."""

    skills: dict[str, tuple[str, ...]]
    objects: tuple[str, ...]
    locations: tuple[str, ...]
    containers: tuple[str, ...]
    directions: tuple[str, ...]

    @staticmethod
    def for_scene(template: Template, objects: tuple[str, ...]) -> Vocabulary:
        return Vocabulary(
            skills=dict(template.skills), objects=tuple(objects),
            locations=tuple(template.locations), containers=template.containers,
            directions=template.directions,
        )

    def names(self, kind: str) -> tuple[str, ...]:
        # A container is also a location: you can go to it or place into it.
        return {"object": self.objects, "location": self.locations,
                "container": self.containers, "direction": self.directions}[kind]

    def kind_of(self, name: str) -> str | None:
        for kind in ("container", "location", "object", "direction"):
            if name in self.names(kind):
                return kind
        return None


def action_calls(vocab: Vocabulary, max_len: int = 64) -> dict[str, tuple[str, tuple[str, ...]]]:
    """Every legal action call in this scene by its text: `place(apple, drawer)` ->
    ("place", ("apple", "drawer")), so the rules never parse what this module wrote."""
    out = {}
    for skill, kinds in vocab.skills.items():
        for args in product(*(vocab.names(k) for k in kinds)):
            text = f"{skill}({', '.join(args)})"
            if len(text) <= max_len:
                out[text] = (skill, args)
    return out


def plan_problems(plan: Plan, vocab: Vocabulary) -> list[str]:
    """Every way the plan disagrees with the grammar's skills and this scene's names."""
    problems = []
    for i, action in enumerate(plan.actions, 1):
        where = f"action {i} {action.render()}"
        kinds = vocab.skills.get(action.skill)
        if kinds is None:
            problems.append(f"{where}: unknown skill {action.skill!r}")
            continue
        if len(action.args) != len(kinds):
            problems.append(f"{where}: wrong arity, {action.skill} takes {len(kinds)} argument(s)")
            continue
        for arg, kind in zip(action.args, kinds, strict=True):
            if arg in vocab.names(kind):
                continue
            actual = vocab.kind_of(arg)
            if actual is None:
                problems.append(f"{where}: unknown {kind} {arg!r}")
            else:
                problems.append(f"{where}: wrong argument kind, {arg!r} is a {actual}, not a {kind}")
    return problems


def validate_plan(plan: Plan, vocab: Vocabulary) -> Plan:
    problems = plan_problems(plan, vocab)
    if problems:
        raise PlanValidationError(problems)
    return plan
