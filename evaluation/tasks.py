"""Task files users bring to `inteliplan eval --tasks FILE.jsonl --template NAME`.

One JSON object per line:

    {"id": "t1", "instruction": "put the coke in the drawer",
     "start": {"robot": {"at": "home", "holding": null},
               "objects": [{"name": "coke", "at": "far_counter", "hidden": false, "unreachable": false}],
               "open": []},
     "goal": {"at": [["coke", "drawer"]], "holding": null, "robot_at": null, "closed": ["drawer"]},
     "guidance": ["it's on the far counter"], "expect": "plan"}

`guidance` (a list of the person's replies), `family` (a label the report groups by) and `expect`
(plan, or a failure category) are optional. The goal may also list `opened` (containers left open),
`visits` (places the plan must go to, in any order) and `any_of` (a list of goals, any one of which
passes; the goal's own keys hold in each). Two of a kind are `coke_1`, `coke_2`. Errors give the
line and field; unknown names and keys come with the closest valid ones, and nothing is silently
dropped.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

from inteliplan.runtime import jsonfile
from inteliplan.runtime.contract import FAILURE_CATEGORIES
from inteliplan.runtime.errors import DataError
from inteliplan.runtime.scene_files import check_scene, scene_world
from inteliplan.runtime.symbolic_world import Goal, WorldState
from inteliplan.runtime.template import Template

TASK_KEYS = {"id", "family", "instruction", "start", "goal", "guidance", "expect"}
START_KEYS = ("robot", "objects", "open")
GOAL_KEYS = {"at", "holding", "robot_at", "closed", "opened", "visits", "any_of"}


@dataclass(frozen=True)
class Task:
    id: str
    instruction: str
    start: WorldState
    hidden: frozenset[str]
    # Any one of these passes ("bring me a soda" with two sodas about): a goal's `any_of`.
    goals: tuple[Goal, ...]
    guidance: tuple[str, ...]
    expect: str | None
    family: str | None = None


def _closest(name: str, options) -> str:
    near = difflib.get_close_matches(str(name), list(options), n=3, cutoff=0.4)
    return f" (closest: {', '.join(near)})" if near else ""


def _field(path: Path, line: int, where: str, expected: str) -> DataError:
    return DataError(str(path), line, f"{where}: {expected}")


def _name(path, line, where, value, options, kind) -> str:
    if not isinstance(value, str) or value not in options:
        raise _field(path, line, where, f"a {kind} of this template, not {value!r}{_closest(value, options)}")
    return value


def _keys(raw: dict, allowed: set[str], path: Path, line: int, where: str) -> None:
    """A misspelt key is an error, not a silently ignored one."""
    for key in sorted(set(raw) - allowed):
        raise _field(path, line, f"{where}{key}", f"one of the keys {sorted(allowed)}{_closest(key, allowed)}")


def _object(raw, path: Path, line: int, where: str) -> dict:
    if not isinstance(raw, dict):
        raise _field(path, line, where, f"an object, not {type(raw).__name__}")
    return raw


def _list(raw, path: Path, line: int, where: str) -> list:
    if not isinstance(raw, list):
        raise _field(path, line, where, f"a list, not {type(raw).__name__}")
    return raw


def parse_task(raw: dict, template: Template, path: Path, line: int) -> Task:
    _keys(raw, TASK_KEYS, path, line, "")
    for key in ("id", "instruction"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise _field(path, line, key, "a non-empty string")
    family = raw.get("family")
    if family is not None and (not isinstance(family, str) or not family):
        raise _field(path, line, "family", "a non-empty string")
    start = _object(raw.get("start"), path, line, "start")
    goal = _object(raw.get("goal"), path, line, "goal")
    # A task's start is a scene (without faults or seed): the scene loader checks it, as for both worlds.
    check_scene(start, template, str(path), line, "start.", START_KEYS)
    world, hidden = scene_world(start, template)
    guidance = _list(raw.get("guidance", []), path, line, "guidance")
    for i, g in enumerate(guidance):
        if not isinstance(g, str) or not g.strip():
            raise _field(path, line, f"guidance[{i}]", "a non-empty string (one reply of the person)")
    return Task(raw["id"], raw["instruction"], world, hidden,
                _parse_goals(goal, world.objects, template, path, line),
                tuple(guidance), _parse_expect(raw.get("expect"), path, line), family)


def _parse_goals(goal: dict, objects: dict, template: Template, path: Path, line: int) -> tuple[Goal, ...]:
    """The goal's own conditions hold in every case; each `any_of` entry adds its own."""
    _keys(goal, GOAL_KEYS, path, line, "goal.")
    if "any_of" not in goal:
        return (_parse_goal(goal, objects, template, path, line, "goal."),)
    options = _list(goal["any_of"], path, line, "goal.any_of")
    if not options:
        raise _field(path, line, "goal.any_of", "a non-empty list of goals")
    common = {k: v for k, v in goal.items() if k != "any_of"}
    out = []
    for i, option in enumerate(options):
        where = f"goal.any_of[{i}]."
        _keys(_object(option, path, line, where[:-1]), GOAL_KEYS - {"any_of"}, path, line, where)
        merged = {**common, **option}
        for key in ("at", "closed", "opened", "visits"):  # lists add up; the rest the option settles
            if key in common and key in option:
                merged[key] = [*_list(common[key], path, line, f"goal.{key}"),
                               *_list(option[key], path, line, f"{where}{key}")]
        out.append(_parse_goal(merged, objects, template, path, line, where))
    return tuple(out)


def _parse_goal(goal: dict, objects: dict, template: Template, path: Path, line: int, where: str) -> Goal:
    pairs = []
    for i, pair in enumerate(_list(goal.get("at", []), path, line, f"{where}at")):
        if not isinstance(pair, list) or len(pair) != 2:
            raise _field(path, line, f"{where}at[{i}]", "a pair [object, location]")
        obj = _name(path, line, f"{where}at[{i}][0]", pair[0], objects, "start object")
        pairs.append((obj, _name(path, line, f"{where}at[{i}][1]", pair[1], template.locations, "location")))
    holding = goal.get("holding")
    if holding is not None:
        _name(path, line, f"{where}holding", holding, objects, "start object")
    robot_at = goal.get("robot_at")
    if robot_at is not None:
        _name(path, line, f"{where}robot_at", robot_at, template.locations, "location")
    closed = tuple(_name(path, line, f"{where}closed[{i}]", c, template.containers, "container")
                   for i, c in enumerate(_list(goal.get("closed", []), path, line, f"{where}closed")))
    opened = tuple(_name(path, line, f"{where}opened[{i}]", c, template.containers, "container")
                   for i, c in enumerate(_list(goal.get("opened", []), path, line, f"{where}opened")))
    visits = tuple(_name(path, line, f"{where}visits[{i}]", v, template.locations, "location")
                   for i, v in enumerate(_list(goal.get("visits", []), path, line, f"{where}visits")))
    if not (pairs or holding or robot_at or closed or opened or visits):
        raise _field(path, line, where.rstrip("."), "at least one of at, holding, robot_at, closed, opened, visits")
    touches = tuple(dict.fromkeys([o for o, _ in pairs] + ([holding] if holding else [])))
    return Goal(tuple(pairs), holding, robot_at, closed, touches, visits, opened)


def _parse_expect(expect, path: Path, line: int) -> str | None:
    if expect is not None and expect != "plan" and expect not in FAILURE_CATEGORIES:
        raise _field(path, line, "expect", f"'plan' or a failure category {FAILURE_CATEGORIES}")
    return expect


def load_tasks(path: Path, template: Template) -> list[Task]:
    tasks, ids = [], set()
    if not path.is_file():
        raise DataError(str(path), 0, "an existing task file (JSONL, one task per line)")
    for n, raw in jsonfile.read_jsonl(path, "task file"):
        if not isinstance(raw, dict):
            raise DataError(str(path), n, "a JSON object")
        task = parse_task(raw, template, path, n)
        if task.id in ids:
            raise _field(path, n, "id", f"a unique id; {task.id!r} is used twice")
        ids.add(task.id)
        tasks.append(task)
    if not tasks:
        raise DataError(str(path), 0, "at least one task")
    return tasks
