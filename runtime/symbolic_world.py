"""A symbolic executor of the skills' preconditions and effects.

The planner uses it to validate a plan before the robot moves, datagen uses it to check every
expected plan it writes, and evaluation scores plans by the goal they reach, not by string.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from inteliplan.runtime.contract import Action, Instance, Plan, Sighting
from inteliplan.runtime.skills import SKILLS, Hand, after, misplaced, problem
from inteliplan.runtime.template import Template

HAND = "hand"


@dataclass(frozen=True)
class WorldState:
    robot_at: str
    holding: str | None
    objects: dict[str, str]  # object -> location (a container name when inside it)
    closed: frozenset[str] = frozenset()
    unreachable: frozenset[str] = frozenset()

    def to_dict(self) -> dict:
        return {"robot_at": self.robot_at, "holding": self.holding, "objects": dict(self.objects),
                "closed": sorted(self.closed), "unreachable": sorted(self.unreachable)}

    @staticmethod
    def from_dict(d: dict) -> WorldState:
        return WorldState(d["robot_at"], d["holding"], dict(d["objects"]),
                          frozenset(d["closed"]), frozenset(d["unreachable"]))


@dataclass(frozen=True)
class Goal:
    """Conditions that must all hold: objects at locations, held, robot position, closed."""

    at: tuple[tuple[str, str], ...] = ()
    holding: str | None = None
    robot_at: str | None = None
    closed: tuple[str, ...] = ()
    # Objects the request is about; anything else that moves is an unrequested side effect.
    touches: tuple[str, ...] = field(default=())
    # Places the robot must stand at some time during the plan, in any order.
    visits: tuple[str, ...] = ()
    opened: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        d = {"at": [list(p) for p in self.at], "holding": self.holding,
             "robot_at": self.robot_at, "closed": list(self.closed),
             "touches": list(self.touches)}
        # Only where set: the records of goals without them read as they always have.
        return {**d, **{k: list(getattr(self, k)) for k in ("visits", "opened") if getattr(self, k)}}

    @staticmethod
    def from_dict(d: dict) -> Goal:
        return Goal(tuple((o, loc) for o, loc in d.get("at", [])), d.get("holding"),
                    d.get("robot_at"), tuple(d.get("closed", [])), tuple(d.get("touches", [])),
                    tuple(d.get("visits", [])), tuple(d.get("opened", [])))


class StepError(Exception):
    """A skill's precondition does not hold; the message says which."""


def step(template: Template, state: WorldState, action: Action, strict: bool = True) -> WorldState:
    """One skill call: the names checked against the template, what the hand and the containers
    allow checked by the skill's definition (`runtime.skills`), then what only the world knows
    (where the object is, whether it is in reach); the definition's effects, and the world's own.
    `strict` (the default, as a person scores a plan): a pick happens where its object stands and
    a place at its target, where a `go`, an open or a close took the robot, or a search that found
    the object (it walks to what it finds). Not strict (the world before 2026-12-23;
    `bench/strict_world.py` measures what it let pass): a pick and a place walk there by
    themselves, as MuJoCo's skills do where `MujocoRobot.strict` is off."""
    if action.skill not in SKILLS:
        raise StepError(f"unknown skill {action.skill}")
    kinds = template.skills.get(action.skill)
    if kinds is not None and len(kinds) != len(action.args):
        raise StepError(f"{action.skill} takes {len(kinds)} argument(s)")
    _check_names(template, state, action)
    containers = frozenset(template.containers)
    hand = Hand(state.holding, containers - state.closed, state.robot_at)
    reason = problem(hand, action, containers)
    if reason:
        raise StepError(reason)
    rule = SKILLS[action.skill].world
    where = _WORLD_CHECKS[rule](state, action.args[0]) if rule else None
    reason = misplaced(action, state.robot_at, where) if strict else None
    if reason:
        raise StepError(reason)
    moved = after(hand, action)
    if strict and SKILLS[action.skill].reveals == "object":
        moved = replace(moved, at=state.objects[action.args[0]])  # the search walks to what it finds
    objects = dict(state.objects)
    if moved.holding is not None and moved.holding != state.holding:
        objects[moved.holding] = HAND  # taken into the hand
    elif state.holding is not None and moved.holding is None:
        objects[state.holding] = moved.at or state.robot_at  # placed where the skill put it
    return replace(state, robot_at=moved.at or where or state.robot_at, holding=moved.holding,
                   objects=objects, closed=containers - moved.open)


def _check_names(template: Template, state: WorldState, action: Action) -> None:
    for kind, arg in zip(template.skills.get(action.skill, ()), action.args, strict=False):
        if kind == "location" and arg not in template.locations:
            raise StepError(f"unknown location {arg}")
        if kind == "container" and arg not in template.containers:
            raise StepError(f"{arg} is not a container")
        if kind == "direction" and arg not in template.directions:
            raise StepError(f"unknown direction {arg}")


def _reachable_object(state: WorldState, obj: str) -> str:
    """Where `obj` stands, where the camera and the gripper can get at it."""
    if obj not in state.objects:
        raise StepError(f"{obj} is not in the scene")
    where = state.objects[obj]
    if where == HAND:
        raise StepError(f"{obj} is already held")
    if where in state.closed:
        raise StepError(f"{obj} is inside the closed {where}")
    return where


def _pick_world(state: WorldState, obj: str) -> str:
    where = _reachable_object(state, obj)
    if obj in state.unreachable:
        raise StepError(f"{obj} is out of reach")
    return where  # the robot ends where the object stood


def _search_world(state: WorldState, obj: str) -> None:
    _reachable_object(state, obj)  # where the robot ends: `step` (it walks there in the strict world)


# What the world checks beyond the hand, by the definition's `world` (and where the robot ends).
_WORLD_CHECKS = {"graspable": _pick_world, "reachable": _search_world}


@dataclass(frozen=True)
class Outcome:
    ok: bool
    reason: str
    final: WorldState | None


def run_plan(template: Template, start: WorldState, plan: Plan,
             strict: bool = True) -> tuple[WorldState, str | None]:
    """Execute symbolically; returns the final state and the first precondition failure."""
    state = start
    for i, action in enumerate(plan.actions, 1):
        try:
            state = step(template, state, action, strict)
        except (StepError, TypeError) as e:
            return state, f"action {i} {action.render()}: {e}"
    return state, None


def visited_places(template: Template, start: WorldState, plan: Plan, strict: bool = True) -> frozenset[str]:
    """Where the robot stands along a plan, the start included, up to its first invalid step."""
    state, places = start, {start.robot_at}
    for action in plan.actions:
        try:
            state = step(template, state, action, strict)
        except (StepError, TypeError):
            break
        places.add(state.robot_at)
    return frozenset(places)


def goal_problems(start: WorldState, final: WorldState, goal: Goal,
                  visited: frozenset[str] = frozenset()) -> list[str]:
    """What keeps `final` from meeting `goal`; `visited`: where the robot stood on the way."""
    problems = [f"{o} is at {final.objects.get(o)}, not {loc}"
                for o, loc in goal.at if final.objects.get(o) != loc]
    missed = [p for p in goal.visits if p not in visited]
    if missed:
        problems.append(f"did not go to {', '.join(missed)}")
    if goal.holding is not None and final.holding != goal.holding:
        problems.append(f"holding {final.holding}, not {goal.holding}")
    if goal.holding is None and final.holding is not None and final.holding not in goal.touches:
        problems.append(f"still holding {final.holding}")
    if goal.robot_at is not None and final.robot_at != goal.robot_at:
        problems.append(f"robot at {final.robot_at}, not {goal.robot_at}")
    problems += [f"the {c} is open" for c in goal.closed if c not in final.closed]
    problems += [f"the {c} is closed" for c in goal.opened if c in final.closed]
    problems += [f"{o} moved but the request did not ask for it"
                 for o, loc in start.objects.items()
                 if final.objects.get(o) != loc and o not in goal.touches]
    return problems


def evaluate_plan(template: Template, start: WorldState, plan: Plan, goal: Goal, strict: bool = True) -> Outcome:
    """Right when every step is valid and the goal holds at the end, with no side effects."""
    final, failure = run_plan(template, start, plan, strict)
    if failure:
        return Outcome(False, failure, final)
    problems = goal_problems(start, final, goal, visited_places(template, start, plan, strict))
    return Outcome(not problems, "; ".join(problems), final)


def base_name(instance: str) -> str:
    """`apple_2` -> `apple`; template object names never end in _<number>."""
    stem, _, suffix = instance.rpartition("_")
    return stem if stem and suffix.isdigit() else instance


SIDES = {1: ("",), 2: ("left", "right"), 3: ("left", "middle", "right")}


def observe(
    template: Template, state: WorldState, mentions: tuple[tuple[str, bool], ...],
    out_of_view: frozenset[str] = frozenset(),
) -> tuple[tuple[Sighting, ...], tuple[tuple[str, bool | None], ...]]:
    """Vision and feasibility lines from a symbolic state, for datagen and for task files.

    An object inside a closed container or out of the camera's view is not seen; what is seen is
    reachable unless marked unreachable. `mentions` are (name, is_category) pairs.
    """
    # What the robot holds counts as seen "at hand": the camera and the gripper both know it.
    visible = [o for o, where in state.objects.items()
               if where not in state.closed and o not in out_of_view]
    sightings, feasibility = [], []
    for name, is_category in mentions:
        if is_category:
            found = [o for o in visible if template.objects[base_name(o)].is_a(name)]
        else:
            found = [o for o in visible if base_name(o) == name]
        sides = SIDES.get(len(found), ("",) * len(found)) if not is_category else ()
        instances = tuple(
            Instance(o, state.objects[o], (sides[i] or None) if sides else None)
            for i, o in enumerate(found)
        )
        sightings.append(Sighting(name, instances, is_category))
        if not found:
            feasibility.append((name, None))
        feasibility += [(o, o not in state.unreachable) for o in found]
    return tuple(sightings), tuple(dict.fromkeys(feasibility))
