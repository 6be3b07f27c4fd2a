"""Task files users bring to `inteliplan eval --tasks FILE.jsonl --template NAME`.

One JSON object per line:

    {"id": "t1", "instruction": "put the coke in the drawer",
     "start": {"robot": {"at": "home", "holding": null},
               "objects": [{"name": "coke", "at": "far_counter", "hidden": false, "unreachable": false}],
               "open": []},
     "goal": {"at": [["coke", "drawer"]], "holding": null, "robot_at": null, "closed": ["drawer"]},
     "guidance": ["it's on the far counter"], "expect": "plan"}

`guidance` and `expect` (plan, or a failure category) are optional. Errors give the line and field;
unknown names come with the closest template names, and nothing is silently dropped.
"""

from __future__ import annotations

import difflib
import json
from dataclasses import dataclass
from pathlib import Path

from runtime.contract import FAILURE_CATEGORIES
from runtime.errors import DataError
from runtime.symbolic import Goal, WorldState, base_name
from runtime.template import Template

TASK_KEYS = {"id", "instruction", "start", "goal", "guidance", "expect"}


@dataclass(frozen=True)
class Task:
    id: str
    instruction: str
    start: WorldState
    hidden: frozenset[str]
    goal: Goal
    guidance: tuple[str, ...]
    expect: str | None


def _closest(name: str, options) -> str:
    near = difflib.get_close_matches(str(name), list(options), n=3, cutoff=0.4)
    return f" (closest: {', '.join(near)})" if near else ""


def _field(path: Path, line: int, where: str, expected: str) -> DataError:
    return DataError(str(path), line, f"{where}: {expected}")


def _name(path, line, where, value, options, kind) -> str:
    if not isinstance(value, str) or value not in options:
        raise _field(path, line, where, f"a {kind} of this template, not {value!r}{_closest(value, options)}")
    return value


def parse_task(raw: dict, template: Template, path: Path, line: int) -> Task:
    unknown = sorted(set(raw) - TASK_KEYS)
    if unknown:
        raise _field(path, line, unknown[0], f"one of the task keys {sorted(TASK_KEYS)}")
    for key in ("id", "instruction"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise _field(path, line, key, "a non-empty string")
    start, goal = raw.get("start"), raw.get("goal")
    if not isinstance(start, dict) or not isinstance(goal, dict):
        raise _field(path, line, "start" if not isinstance(start, dict) else "goal", "an object")
    locs = template.locations
    objects, hidden, unreachable = {}, set(), set()
    for i, o in enumerate(start.get("objects", [])):
        name = o.get("name") if isinstance(o, dict) else None
        if not isinstance(name, str) or base_name(name) not in template.objects:
            raise _field(path, line, f"start.objects[{i}].name",
                         f"an object of this template, not {name!r}{_closest(name, template.objects)}")
        objects[name] = _name(path, line, f"start.objects[{i}].at", o.get("at"), locs, "location")
        if o.get("hidden"):
            hidden.add(name)
        if o.get("unreachable"):
            unreachable.add(name)
    robot = start.get("robot", {})
    at = _name(path, line, "start.robot.at", robot.get("at", template.home), locs, "location")
    holding = robot.get("holding")
    if holding is not None:
        if base_name(str(holding)) not in template.objects:
            raise _field(path, line, "start.robot.holding", f"an object, not {holding!r}")
        objects[holding] = "hand"
    for c in start.get("open", []):
        _name(path, line, "start.open", c, template.containers, "container")
    closed = frozenset(c for c in template.containers if c not in start.get("open", []))
    return Task(raw["id"], raw["instruction"],
                WorldState(at, holding, objects, closed, frozenset(unreachable)), frozenset(hidden),
                _parse_goal(goal, objects, template, path, line),
                tuple(raw.get("guidance", [])), _parse_expect(raw.get("expect"), path, line))


def _parse_goal(goal: dict, objects: dict, template: Template, path: Path, line: int) -> Goal:
    pairs = []
    for i, pair in enumerate(goal.get("at", [])):
        if not isinstance(pair, list) or len(pair) != 2:
            raise _field(path, line, f"goal.at[{i}]", "a pair [object, location]")
        obj = _name(path, line, f"goal.at[{i}][0]", pair[0], objects, "start object")
        pairs.append((obj, _name(path, line, f"goal.at[{i}][1]", pair[1], template.locations, "location")))
    holding = goal.get("holding")
    if holding is not None:
        _name(path, line, "goal.holding", holding, objects, "start object")
    robot_at = goal.get("robot_at")
    if robot_at is not None:
        _name(path, line, "goal.robot_at", robot_at, template.locations, "location")
    closed = tuple(_name(path, line, "goal.closed", c, template.containers, "container")
                   for c in goal.get("closed", []))
    if not (pairs or holding or robot_at or closed):
        raise _field(path, line, "goal", "at least one of at, holding, robot_at, closed")
    touches = tuple(dict.fromkeys([o for o, _ in pairs] + ([holding] if holding else [])))
    return Goal(tuple(pairs), holding, robot_at, closed, touches)


def _parse_expect(expect, path: Path, line: int) -> str | None:
    if expect is not None and expect != "plan" and expect not in FAILURE_CATEGORIES:
        raise _field(path, line, "expect", f"'plan' or a failure category {FAILURE_CATEGORIES}")
    return expect


def load_tasks(path: Path, template: Template) -> list[Task]:
    tasks, ids = [], set()
    for n, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not text.strip():
            continue
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as e:
            raise DataError(str(path), n, f"one JSON object per line ({e.msg})") from None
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
