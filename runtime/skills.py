"""The skill table: what each skill needs of the hand and the containers, and what it changes.

Three layers check plans, and all three read this one table:
- the symbolic world (`symbolic.step`), which adds what only it knows (where each object is, what
  is out of reach);
- the decoder's preconditions (`constrained.Preconditions`), which add the round's rules (what
  was asked for, where there is reason to go);
- the episode's check of a plan before it runs (`episode.hand_problems`).
A skill a template declares in `skills.json` needs a row here; a new skill is that row plus the
template's data (tests/runtime/test_skills.py adds one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol


class Call(Protocol):
    """A skill call (`contract.Action`); the table needs nothing else of the contract, so that the
    template loader can read it."""

    skill: str
    args: tuple[str, ...]


@dataclass(frozen=True)
class Hand:
    """What every layer knows: what the hand holds, which containers stand open, and where the
    robot stands (None: not known, as after a pick, for a layer that does not track objects)."""

    holding: str | None = None
    open: frozenset[str] = frozenset()
    at: str | None = None


Check = Callable[[Hand, tuple[str, ...], frozenset[str]], str | None]  # (hand, args, containers)
Apply = Callable[[Hand, tuple[str, ...]], Hand]


@dataclass(frozen=True)
class Skill:
    check: Check  # the reason the skill cannot run from this hand, or None
    apply: Apply


def _empty_hand(h: Hand, verb: str) -> str | None:
    return f"the hand must be empty to {verb}, it holds {h.holding}" if h.holding else None


def _pick(h: Hand, args: tuple[str, ...], containers: frozenset[str]) -> str | None:
    return f"the hand already holds {h.holding}" if h.holding is not None else None


def _place(h: Hand, args: tuple[str, ...], containers: frozenset[str]) -> str | None:
    obj, loc = args
    if h.holding != obj:
        return f"the hand does not hold {obj}"
    return f"the {loc} is closed" if loc in containers and loc not in h.open else None


def _open(h: Hand, args: tuple[str, ...], containers: frozenset[str]) -> str | None:
    return f"the {args[0]} is already open" if args[0] in h.open else _empty_hand(h, "open")


def _close(h: Hand, args: tuple[str, ...], containers: frozenset[str]) -> str | None:
    if args[0] not in h.open:
        return f"the {args[0]} is already closed"
    return _empty_hand(h, "close")


def _search(h: Hand, args: tuple[str, ...], containers: frozenset[str]) -> str | None:
    return f"the hand already holds {args[0]}" if h.holding == args[0] else None


def _anything(h: Hand, args: tuple[str, ...], containers: frozenset[str]) -> str | None:
    return None


SKILLS: dict[str, Skill] = {
    "go": Skill(_anything, lambda h, a: replace(h, at=a[0])),
    "pick": Skill(_pick, lambda h, a: replace(h, holding=a[0], at=None)),  # at: where the object was
    "place": Skill(_place, lambda h, a: replace(h, holding=None, at=a[1])),
    "open": Skill(_open, lambda h, a: replace(h, open=h.open | {a[0]}, at=a[0])),
    "close": Skill(_close, lambda h, a: replace(h, open=h.open - {a[0]}, at=a[0])),
    "search": Skill(_search, lambda h, a: h),
    "turn": Skill(_anything, lambda h, a: h),
}


class UnknownSkill(KeyError):
    """A skill with no row in the table."""


def skill(name: str) -> Skill:
    if name not in SKILLS:
        raise UnknownSkill(f"skill {name!r} has no row in runtime/skills.py SKILLS")
    return SKILLS[name]


def problem(hand: Hand, action: Call, containers: frozenset[str]) -> str | None:
    return skill(action.skill).check(hand, tuple(action.args), containers)


def after(hand: Hand, action: Call) -> Hand:
    return skill(action.skill).apply(hand, tuple(action.args))
