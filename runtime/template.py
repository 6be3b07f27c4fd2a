"""Robot/scene templates: `robot_templates/<name>/{skills,locations,objects}.json`.

A new robot or scene is a new folder, not new code. Every file is validated on load and every
error names the file and the key, because templates are written by hand.
"""

from __future__ import annotations

import difflib
import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from inteliplan.runtime import jsonfile
from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.language import Language, load_language
from inteliplan.runtime.skills import SKILLS

ARG_KINDS = ("object", "location", "container", "direction")
LOCATION_KINDS = ("place", "user", "surface", "container", "disposal")
TEMPLATE_FILES = ("skills.json", "locations.json", "objects.json")
# What the robot does when a request fits several things in view (runtime/choice.py): the
# template's `policy.json` says, and `plan` / `eval --ambiguity` override it.
AMBIGUITY = ("ask", "choose")
# What it does when a thing asked for is seen nowhere and a container stands closed
# (runtime/episode.py): ask where to look (the paper's question), or look in the container first.
UNSEEN = ("ask", "look")
POLICY_FILE = "policy.json"  # optional; not in the template's hash: it changes no prompt


@dataclass(frozen=True)
class Location:
    name: str
    kind: str
    phrases: tuple[str, ...]
    height: float | None = None


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    seen: bool
    categories: tuple[str, ...]
    phrases: tuple[str, ...]
    shape: str
    size: tuple[float, ...]
    rgba: tuple[float, ...]
    aliases: tuple[str, ...] = ()  # more names people use; grounding reads them, the splits' phrasings do not
    attributes: tuple[str, ...] = ()  # ids of `attributes` in objects.json: what it is like or for

    def is_a(self, kind: str) -> bool:
        """Of this category, or with this attribute."""
        return kind in self.categories or kind in self.attributes


@dataclass(frozen=True)
class Category:
    """A kind of object (`drink`) or an attribute (`sweet`, `for_cleaning`): its phrases name it
    ("something to drink"); its cues imply it without naming it ("I'm parched")."""

    name: str
    phrases: tuple[str, ...]
    cues: tuple[str, ...] = ()


@dataclass(frozen=True)
class Template:
    name: str
    robot: str
    skills: dict[str, tuple[str, ...]]
    directions: tuple[str, ...]
    locations: dict[str, Location]
    home: str
    user: str
    objects: dict[str, ObjectSpec]
    categories: dict[str, Category]
    sha256: str
    attributes: dict[str, Category] = field(default_factory=dict)
    lang: Language = field(default_factory=load_language)
    folder: Path = Path()  # where it was read from: its world.json, scenes/ and robot live there
    ambiguity: str = "ask"  # ask (the paper's question) | choose (the robot takes one and says so)
    unseen: str = "ask"  # ask (the paper's question) | look (in the closed containers first)

    @property
    def containers(self) -> tuple[str, ...]:
        return tuple(n for n, loc in self.locations.items() if loc.kind == "container")

    @property
    def surfaces(self) -> tuple[str, ...]:
        return tuple(n for n, loc in self.locations.items() if loc.kind == "surface")

    def objects_where(self, seen: bool) -> tuple[str, ...]:
        return tuple(n for n, o in self.objects.items() if o.seen == seen)

    def members(self, category: str) -> tuple[str, ...]:
        """The objects of a category or with an attribute."""
        return tuple(n for n, o in self.objects.items() if o.is_a(category))

    def kinds(self) -> dict[str, Category]:
        """Categories and attributes: what a request may ask for without naming an object."""
        return {**self.categories, **self.attributes}


_MEMO: dict[tuple[str, str, str, str], Any] = {}


def per_template(fn: Callable[[Template], Any]) -> Callable[[Template], Any]:
    """Once per template (templates are frozen, but hold dicts, so they do not hash)."""
    def wrapped(template: Template) -> Any:
        key = (fn.__module__, fn.__qualname__, template.name, template.sha256)
        if key not in _MEMO:
            _MEMO[key] = fn(template)
        return _MEMO[key]
    return wrapped


def templates_root() -> Path:
    return Path(str(resources.files("inteliplan.robot_templates")))


def available_templates() -> list[str]:
    root = templates_root()
    return sorted(p.name for p in root.iterdir() if (p / "skills.json").is_file())


def load_template(name_or_dir: str | Path) -> Template:
    """Load a template by name (a folder of `robot_templates/`) or from a folder path."""
    folder = Path(name_or_dir)
    if not folder.is_dir():
        folder = templates_root() / str(name_or_dir)
    if not folder.is_dir():
        raise TemplateError(
            str(name_or_dir), "", f"a template folder; known: {', '.join(available_templates())}"
        )
    raw = {f: read_json(folder / f) for f in TEMPLATE_FILES}
    skills, directions, robot = _parse_skills(folder / "skills.json", raw["skills.json"])
    locations, home, user = _parse_locations(folder / "locations.json", raw["locations.json"])
    objects, categories, attributes = _parse_objects(folder / "objects.json", raw["objects.json"])
    _check_names_disjoint(folder, locations, objects, {**categories, **attributes})
    lang = raw["skills.json"].get("language", "en")
    if not isinstance(lang, str):
        raise TemplateError(str(folder / "skills.json"), "language", "a language code such as \"en\"")
    digest = hashlib.sha256()
    for f in TEMPLATE_FILES:
        digest.update((folder / f).read_bytes())
    return Template(
        name=folder.name, robot=robot, skills=skills, directions=directions,
        locations=locations, home=home, user=user, objects=objects, categories=categories,
        sha256=digest.hexdigest(), attributes=attributes, lang=load_language(lang), folder=folder,
        **_parse_policy(folder / POLICY_FILE),
    )


def _parse_policy(path: Path) -> dict[str, str]:
    """The template's policies: `{"ambiguity": "ask" | "choose", "unseen": "ask" | "look"}`,
    each optional and `ask` where not given; no file is both `ask`."""
    choices = {"ambiguity": AMBIGUITY, "unseen": UNSEEN}
    if not path.is_file():
        return {k: "ask" for k in choices}
    raw = read_json(path)
    unknown = sorted(set(raw) - set(choices))
    if unknown:
        raise TemplateError(str(path), unknown[0], f"only the keys {' and '.join(choices)}")
    out = {}
    for key, allowed in choices.items():
        value = _get(path, raw, key, str) if key in raw else "ask"
        if value not in allowed:
            raise TemplateError(str(path), key, f"one of {', '.join(allowed)}, not {value!r}")
        out[key] = value
    return out


def read_json(path: Path) -> dict[str, Any]:
    """A template file's JSON object; a missing file, bad JSON or a key given twice is a
    TemplateError naming the file and the line."""
    if not path.is_file():
        raise TemplateError(str(path), "", "this file to exist")
    try:
        data = jsonfile.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise TemplateError(str(path), f"line {e.lineno}", f"valid JSON ({e.msg})") from None
    except jsonfile.DuplicateKeyError as e:
        raise TemplateError(str(path), f"line {e.line}", str(e)) from None
    if not isinstance(data, dict):
        raise TemplateError(str(path), "", "a JSON object at the top level")
    return data


def _get(path: Path, obj: dict[str, Any], key: str, typ: type | tuple[type, ...], where: str = ""):
    full = f"{where}.{key}" if where else key
    if key not in obj:
        raise TemplateError(str(path), full, "this key to be present")
    value = obj[key]
    if not isinstance(value, typ) or isinstance(value, bool) and typ is not bool:
        names = typ.__name__ if isinstance(typ, type) else " or ".join(t.__name__ for t in typ)
        raise TemplateError(str(path), full, f"a value of type {names}")
    return value


def _str_list(path: Path, obj: dict[str, Any], key: str, where: str) -> tuple[str, ...]:
    items = _get(path, obj, key, list, where)
    if not items or not all(isinstance(s, str) and s for s in items):
        raise TemplateError(str(path), f"{where}.{key}", "a non-empty list of non-empty strings")
    return tuple(items)


def _identifier(path: Path, name: str, where: str) -> str:
    if not name or not all(c.islower() or c.isdigit() or c == "_" for c in name):
        raise TemplateError(str(path), where, "a lower_snake_case identifier")
    return name


def _parse_skills(path: Path, raw: dict[str, Any]):
    robot = _get(path, raw, "robot", str)
    skills_raw = _get(path, raw, "skills", dict)
    skills: dict[str, tuple[str, ...]] = {}
    for name, kinds in skills_raw.items():
        _identifier(path, name, f"skills.{name}")
        if not isinstance(kinds, list) or not kinds or any(k not in ARG_KINDS for k in kinds):
            raise TemplateError(
                str(path), f"skills.{name}", f"a non-empty list of argument kinds from {ARG_KINDS}"
            )
        if name not in SKILLS:
            raise TemplateError(str(path), f"skills.{name}",
                                f"a skill defined in runtime/skills.py SKILLS ({', '.join(SKILLS)})")
        if tuple(kinds) != SKILLS[name].signature:
            raise TemplateError(str(path), f"skills.{name}",
                                f"the argument kinds defined in runtime/skills.py: {list(SKILLS[name].signature)}")
        skills[name] = tuple(kinds)
    directions = _str_list(path, raw, "directions", "")
    for d in directions:
        _identifier(path, d, "directions")
    return skills, directions, robot


def _parse_locations(path: Path, raw: dict[str, Any]):
    table = _get(path, raw, "locations", dict)
    locations: dict[str, Location] = {}
    for name, spec in table.items():
        where = f"locations.{name}"
        _identifier(path, name, where)
        if not isinstance(spec, dict):
            raise TemplateError(str(path), where, "an object with kind and phrases")
        _no_unknown_keys(path, spec, ("kind", "phrases", "height", "opening"), where)
        kind = _get(path, spec, "kind", str, where)
        if kind not in LOCATION_KINDS:
            raise TemplateError(str(path), f"{where}.kind", f"one of {LOCATION_KINDS}")
        height = spec.get("height")
        if height is not None and not isinstance(height, int | float):
            raise TemplateError(str(path), f"{where}.height", "a number in metres")
        locations[name] = Location(name, kind, _str_list(path, spec, "phrases", where), height)
    home, user = _get(path, raw, "home", str), _get(path, raw, "user", str)
    for key, value in (("home", home), ("user", user)):
        if value not in locations:
            raise TemplateError(str(path), key, "the name of a location in `locations`")
    return locations, home, user


def _parse_kinds(path: Path, raw: dict[str, Any], key: str) -> dict[str, Category]:
    table = _get(path, raw, key, dict) if key == "categories" or key in raw else {}
    out = {}
    for name, spec in table.items():
        where = f"{key}.{name}"
        _identifier(path, name, where)
        if not isinstance(spec, dict):
            raise TemplateError(str(path), where, "an object with phrases (and optional cues)")
        _no_unknown_keys(path, spec, ("phrases", "cues"), where)
        cues = _str_list(path, spec, "cues", where) if "cues" in spec else ()
        out[name] = Category(name, _str_list(path, spec, "phrases", where), cues)
    return out


def _no_unknown_keys(path: Path, spec: dict[str, Any], known: tuple[str, ...], where: str) -> None:
    for key in spec:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise TemplateError(str(path), f"{where}.{key}", f"one of {', '.join(known)}{hint}")


def _parse_objects(path: Path, raw: dict[str, Any]):
    categories = _parse_kinds(path, raw, "categories")
    attributes = _parse_kinds(path, raw, "attributes")
    for name in set(categories) & set(attributes):
        raise TemplateError(str(path), f"attributes.{name}", "a name that is not also a category")
    objects = {}
    for name, spec in _get(path, raw, "objects", dict).items():
        objects[name] = _parse_object(path, name, spec, categories, attributes)
    for seen in (True, False):
        if not any(o.seen == seen for o in objects.values()):
            raise TemplateError(str(path), "objects", f"at least one object with seen={seen}")
    return objects, categories, attributes


# MuJoCo's size numbers per geom type: a radius; a radius and a half-length; three half-sizes.
_SIZE_NUMBERS = {"sphere": 1, "capsule": 2, "cylinder": 2, "box": 3}


def _parse_object(path: Path, name: str, spec: Any, categories: dict[str, Category],
                  attributes: dict[str, Category]) -> ObjectSpec:
    where = f"objects.{name}"
    _identifier(path, name, where)
    if "_" in name and name.rsplit("_", 1)[1].isdigit():
        # `apple_2` is how instances are named, so a template object may not look like one.
        raise TemplateError(str(path), where, "a name that does not end in _<number>")
    if not isinstance(spec, dict):
        raise TemplateError(str(path), where, "an object with seen, categories and phrases")
    _no_unknown_keys(path, spec, ("seen", "categories", "phrases", "aliases", "attributes", "shape",
                                  "size", "rgba"), where)
    seen = _get(path, spec, "seen", bool, where)
    cats = _str_list(path, spec, "categories", where)
    for c in cats:
        if c not in categories:
            raise TemplateError(str(path), f"{where}.categories", f"known categories, not {c!r}")
    shape = _get(path, spec, "shape", str, where)
    if shape not in ("sphere", "box", "cylinder", "capsule"):
        raise TemplateError(str(path), f"{where}.shape", "sphere, box, cylinder or capsule")
    size_raw = _get(path, spec, "size", list, where)
    n = _SIZE_NUMBERS[shape]
    if len(size_raw) != n or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and x > 0 for x in size_raw):
        raise TemplateError(str(path), f"{where}.size",
                            f"{n} positive number{'s' if n > 1 else ''} in metres for a {shape}")
    size = tuple(float(x) for x in size_raw)
    rgba_raw = _get(path, spec, "rgba", list, where)
    if len(rgba_raw) != 4 or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and 0 <= x <= 1 for x in rgba_raw):
        raise TemplateError(str(path), f"{where}.rgba", "four numbers from 0 to 1")
    rgba = tuple(float(x) for x in rgba_raw)
    phrases = _str_list(path, spec, "phrases", where)
    aliases = _str_list(path, spec, "aliases", where) if "aliases" in spec else ()
    attrs = _str_list(path, spec, "attributes", where) if "attributes" in spec else ()
    for x in attrs:
        if x not in attributes:
            raise TemplateError(str(path), f"{where}.attributes", f"known attributes, not {x!r}")
    return ObjectSpec(name, seen, cats, phrases, shape, size, rgba, aliases, attrs)


def _check_names_disjoint(folder: Path, locations, objects, categories) -> None:
    for name in objects:
        if name in locations or name in categories:
            raise TemplateError(
                str(folder / "objects.json"), f"objects.{name}",
                "a name that is not also a location or category",
            )
