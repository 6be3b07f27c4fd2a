"""The skill registry: each skill defined once, for every layer that reads plans.

A skill's definition holds its signature (the kinds of its arguments), what it needs of the hand
and the containers and what it changes there, what the symbolic world checks beyond that, which
of the round's rules bound it, and its progress hints for the decoder. Its MuJoCo motion is the
function registered under the same name in `runtime/sim/skill_motions.py` (`@motion`).

The readers:
- the template loader: a skill that `skills.json` lists needs a definition here, with the same
  argument kinds; a MuJoCo robot also needs its motion (`sim.skill_motions.check_motions`);
- the symbolic world (`symbolic_world.step`) and the symbolic robot (`symbolic_robot`);
- the decoder's preconditions and progress rules (`contract.round.Preconditions`);
- the episode's check of a plan before it runs (`episode.hand_problems`).
A new skill is one `Skill` in `SKILLS` plus its motion (tests/runtime/test_skills.py adds one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol


class Call(Protocol):
    """A skill call (`contract.Action`); the registry needs nothing else of the contract, so that
    the template loader can read it."""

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


def _anything(h: Hand, args: tuple[str, ...], containers: frozenset[str]) -> str | None:
    return None


def _stays(h: Hand, args: tuple[str, ...]) -> Hand:
    return h


@dataclass(frozen=True)
class Skill:
    signature: tuple[str, ...]  # argument kinds: object, location, container, direction
    check: Check = _anything  # the reason the skill cannot run from this hand, or None
    apply: Apply = _stays  # the hand, the open containers and where the robot stands after it
    # The symbolic world's check of the object argument beyond the hand: "reachable" (in the
    # scene, not held, not shut in; the robot ends where it stood) or "graspable" (that, and not
    # out of reach; the robot ends where the object stood). None: nothing more.
    world: str | None = None
    grasps: bool = False  # takes its object into the hand: the round's barred and requested objects bound it
    releases: bool = False  # puts its object down where its location argument says
    # The round's place set that bounds an argument (`contract.RoundPlaces` field, argument index).
    bound: tuple[str, int] | None = None
    drives: bool = False  # moves the base: the progress rules against going in circles apply
    looks: bool = False  # looks with the camera: not from where it stands at a closed container
    # The symbolic robot's perception: "object" (finds its object out of view, walking to it),
    # "room" (brings the whole room into view). None: sees nothing new.
    reveals: str | None = None
    then: str | None = None  # progress: the next action must be this skill (a turn before a search)
    shuts: bool = False  # closes its container: the decoder closes one only with a reason to

    @property
    def handles(self) -> bool:
        """Acts on its object (a pick, a place): what counts as moving what was asked for."""
        return self.grasps or self.releases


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


SKILLS: dict[str, Skill] = {
    "go": Skill(("location",), apply=lambda h, a: replace(h, at=a[0]), bound=("stops", 0), drives=True),
    # at: None, where the object was (the symbolic world knows; the hand alone does not)
    "pick": Skill(("object",), _pick, lambda h, a: replace(h, holding=a[0], at=None), world="graspable",
                  grasps=True),
    "place": Skill(("object", "location"), _place, lambda h, a: replace(h, holding=None, at=a[1]),
                   releases=True, bound=("destinations", 1)),
    "open": Skill(("container",), _open, lambda h, a: replace(h, open=h.open | {a[0]}, at=a[0]),
                  bound=("openable", 0)),
    "close": Skill(("container",), _close, lambda h, a: replace(h, open=h.open - {a[0]}, at=a[0]),
                   bound=("openable", 0), shuts=True),
    "search": Skill(("object",), _search, world="reachable", looks=True, reveals="object"),
    "turn": Skill(("direction",), reveals="room", then="search"),
    # Turn the head to a location from where the robot stands, to show the person what it looks
    # at; nothing else changes. No shipped template lists it yet (its prompts would change).
    "look": Skill(("location",), looks=True),
}


class UnknownSkill(KeyError):
    """A skill with no definition in the registry."""


def skill(name: str) -> Skill:
    if name not in SKILLS:
        raise UnknownSkill(f"skill {name!r} has no definition in runtime/skills.py SKILLS")
    return SKILLS[name]


def problem(hand: Hand, action: Call, containers: frozenset[str]) -> str | None:
    return skill(action.skill).check(hand, tuple(action.args), containers)


def after(hand: Hand, action: Call) -> Hand:
    return skill(action.skill).apply(hand, tuple(action.args))


def misplaced(action: Call, at: str | None, where: str | None) -> str | None:
    """The strict world's rule, for the symbolic world and the decoder alike: a skill that grasps
    acts where its object stands (`where`), one that releases at its location argument. None
    where the rule holds, or where the robot's place (`at`) or the object's is not known."""
    definition = skill(action.skill)
    if at is None:
        return None
    if definition.grasps and where is not None and where != at:
        return f"the robot is at {at}, not at the {where} where {action.args[0]} is"
    if definition.releases and action.args[-1] != at:
        return f"the robot is at {at}, not at the {action.args[-1]}"
    return None
