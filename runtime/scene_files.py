"""The scene file, read and checked once for both worlds (the symbolic robot and MuJoCo).

    {"robot": {"at": L, "holding": O|null},
     "objects": [{"name": O, "at": L, "hidden": false, "unreachable": false}],
     "open": [containers], "faults": {skill: reason}, "seed": N}

Every error names the file, the line and the field, with the closest valid key or name; a
misspelt key, a duplicate object or a container that is not one is an error, never ignored.
"""

from __future__ import annotations

import json
from pathlib import Path

from inteliplan.runtime import jsonfile
from inteliplan.runtime.errors import DataError, closest, line_of
from inteliplan.runtime.symbolic_world import WorldState, base_name
from inteliplan.runtime.template import Template

SCENE_KEYS = ("robot", "objects", "open", "faults", "seed")
ROBOT_KEYS = ("at", "holding")
OBJECT_KEYS = ("name", "at", "hidden", "unreachable")


def read_scene(path: Path, template: Template) -> dict:
    """The scene at `path`, checked (`check_scene`)."""
    try:
        raw = jsonfile.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise DataError(str(path), e.lineno, f"valid JSON ({e.msg})") from None
    except jsonfile.DuplicateKeyError as e:
        raise DataError(str(path), e.line, str(e)) from None
    except UnicodeDecodeError as e:
        raise DataError(str(path), 0, f"UTF-8 text ({e.reason})") from None
    except OSError as e:
        raise DataError(str(path), 0, f"a readable scene file ({e.strerror or e})") from None
    check_scene(raw, template, str(path))
    return raw


def check_scene(raw: object, template: Template, source: str, line: int | None = None, prefix: str = "",
                keys: tuple[str, ...] = SCENE_KEYS) -> None:
    """Check a scene for `template`; raises DataError naming the field. `line`: where in `source`
    the scene stands (a task file's line; else looked up in the file by value), `prefix` the
    start of its field names there and `keys` the keys allowed at its top (a task's `start` is
    a scene without faults or seed)."""
    def fail(value, expected: str):
        raise DataError(source, line_of(source, value) if line is None else line, prefix + expected)

    if not isinstance(raw, dict):
        fail(None, f"a JSON object (a scene), not {type(raw).__name__}")
    _keys(raw, keys, "", fail)
    robot = raw.get("robot", {})
    if not isinstance(robot, dict):
        fail(robot, f"robot to be an object, not {type(robot).__name__}")
    _keys(robot, ROBOT_KEYS, "robot.", fail)
    at = robot.get("at", template.home)
    if not _named(at, template.locations):
        fail(at, f"robot.at to be a {template.name} location, not {at!r}{closest(at, template.locations)}")
    objects = raw.get("objects", [])
    if not isinstance(objects, list):
        fail(objects, f"objects to be a list, not {type(objects).__name__}")
    names = set()
    for i, o in enumerate(objects):
        if not isinstance(o, dict):
            fail(o, f"objects[{i}] to be an object, not {type(o).__name__}")
        _keys(o, OBJECT_KEYS, f"objects[{i}].", fail)
        name, where = o.get("name"), o.get("at")
        if not isinstance(name, str) or base_name(name) not in template.objects:
            fail(name, f"objects[{i}].name to be a {template.name} object, not {name!r}"
                       f"{closest(name, template.objects)}")
        if name in names:
            fail(name, f"objects[{i}].name used once; {name!r} is listed twice (two of a kind: {name}_1, {name}_2)")
        names.add(name)
        if not _named(where, template.locations):
            fail(where, f"objects[{i}].at to be a {template.name} location, not {where!r}"
                        f"{closest(where, template.locations)}")
        for flag in ("hidden", "unreachable"):
            if not isinstance(o.get(flag, False), bool):
                fail(o[flag], f"objects[{i}].{flag} to be true or false, not {o[flag]!r}")
    holding = robot.get("holding")
    if holding is not None and (not isinstance(holding, str) or base_name(holding) not in template.objects
                                or holding in names):
        fail(holding, f"robot.holding to be null or a {template.name} object not also in objects, not {holding!r}")
    _check_open_and_faults(raw, template, fail)


def scene_world(raw: dict, template: Template) -> tuple[WorldState, frozenset[str]]:
    """A checked scene as the symbolic world state, with the objects it hides."""
    objects = {o["name"]: o["at"] for o in raw.get("objects", [])}
    hidden = frozenset(o["name"] for o in raw.get("objects", []) if o.get("hidden"))
    unreachable = frozenset(o["name"] for o in raw.get("objects", []) if o.get("unreachable"))
    robot = raw.get("robot", {})
    holding = robot.get("holding")
    if holding:
        objects[holding] = "hand"
    closed = frozenset(c for c in template.containers if c not in raw.get("open", []))
    return WorldState(robot.get("at", template.home), holding, objects, closed, unreachable), hidden


def _check_open_and_faults(raw: dict, template: Template, fail) -> None:
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**32:
        fail(seed, f"seed to be a whole number from 0 to 2^32 - 1, not {seed!r}")
    opened = raw.get("open", [])
    if not isinstance(opened, list):
        fail(opened, f"open to be a list of containers, not {type(opened).__name__}")
    for i, c in enumerate(opened):
        if not _named(c, template.containers):
            fail(c, f"open[{i}] to be a {template.name} container, not {c!r}{closest(c, template.containers)}")
    faults = raw.get("faults", {})
    if not isinstance(faults, dict):
        fail(faults, f"faults to be an object (skill: reason), not {type(faults).__name__}")
    for skill, reason in faults.items():
        if skill not in template.skills:
            fail(skill, f"faults keys to be skills ({', '.join(template.skills)}), not {skill!r}"
                        f"{closest(skill, template.skills)}")
        if not isinstance(reason, str):
            fail(reason, f"faults.{skill} to be a reason (a string), not {reason!r}")


def _named(value: object, names) -> bool:
    """Is `value` one of `names`? A list or an object given for a name is not (and a dict
    lookup with one would raise TypeError: unhashable)."""
    return isinstance(value, str) and value in names


def _keys(raw: dict, allowed: tuple[str, ...], where: str, fail) -> None:
    for key in raw:
        if key not in allowed:
            fail(key, f"{where}{key} to be one of the keys {', '.join(allowed)}{closest(key, allowed)}")
