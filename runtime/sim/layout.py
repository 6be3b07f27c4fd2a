"""The furniture of a scene as primitive boxes, from `robot_templates/<t>/world.json`.

Each piece has a local frame on the floor at its footprint centre, with +x pointing out of its
front, where the robot stands. Everything downstream (MuJoCo, the placo collision model, object
placement, mapping detections to locations) reads the same boxes, so the planner's world, the
physics and the kinematics never disagree about where the furniture is.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from inteliplan.runtime.errors import TemplateError

WOOD = (0.62, 0.45, 0.30, 1.0)
DARK_WOOD = (0.40, 0.28, 0.18, 1.0)
WHITE = (0.85, 0.85, 0.82, 1.0)
STEEL = (0.5, 0.52, 0.55, 1.0)
STANDOFF = 0.36  # base centre to the front edge: 0.24 m base radius plus a margin
TYPES = ("dock", "user", "table", "counter", "shelf", "cupboard", "drawer", "bin", "bowl")


@dataclass(frozen=True)
class Box:
    name: str
    pos: tuple[float, float, float]  # centre, in the owner's frame
    half: tuple[float, float, float]
    rgba: tuple[float, ...] = WOOD
    collide: bool = True


@dataclass(frozen=True)
class Part:
    """A moving part (a door on a hinge, a drawer on a slide), driven through its joint."""

    name: str
    joint: str  # "hinge" | "slide"
    anchor: tuple[float, float, float]  # joint origin in the furniture frame
    axis: tuple[float, float, float]
    range: tuple[float, float]
    open: float
    boxes: tuple[Box, ...]
    handle: tuple[float, float, float]  # in the part frame


@dataclass(frozen=True)
class Region:
    """Where objects rest: a rectangle at height z, in the furniture frame or its part's frame."""

    center: tuple[float, float]
    half: tuple[float, float]
    z: float
    part: str | None = None
    # The free space kept between two objects' footprints: room for the fingers where the robot
    # grasps things one by one, little in a bowl or a bin, where things lie side by side.
    gap: float = 0.03
    # Where a reachable object may stand along the depth, in half-depths from the centre (+1 is
    # the front edge): the front 60% of a table, the whole floor of a bin (things drop in from
    # above), the far half of a bowl.
    depth: tuple[float, float] = (-0.2, 1.0)


@dataclass(frozen=True)
class Furniture:
    name: str
    type: str
    pose: tuple[float, float, float]
    size: tuple[float, float, float]  # width (local y), depth (local x), height
    boxes: tuple[Box, ...] = ()
    parts: tuple[Part, ...] = ()
    region: Region | None = None
    stand_override: tuple[float, float, float] | None = None

    @property
    def width(self) -> float:
        return self.size[0]

    @property
    def depth(self) -> float:
        return self.size[1]

    @property
    def height(self) -> float:
        return self.size[2]

    def to_world(self, p: tuple[float, float, float]) -> tuple[float, float, float]:
        x, y, yaw = self.pose
        c, s = math.cos(yaw), math.sin(yaw)
        return (x + c * p[0] - s * p[1], y + s * p[0] + c * p[1], p[2])

    def to_local(self, p) -> tuple[float, float, float]:
        x, y, yaw = self.pose
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = p[0] - x, p[1] - y
        return (c * dx + s * dy, -s * dx + c * dy, p[2])

    def stand_pose(self) -> tuple[float, float, float]:
        """Where the base stops for go(this): in front of the front edge, facing it."""
        if self.stand_override:
            return self.stand_override
        reach = self.depth / 2 + STANDOFF + (0.45 if self.type == "drawer" else 0.0)
        x, y, _ = self.to_world((reach, 0.0, 0.0))
        return (x, y, _wrap(self.pose[2] + math.pi))

    def contains(self, p, margin: float = 0.06, open_extra: float = 0.0) -> bool:
        """Is a world point within this piece's volume (drawers reach out by `open_extra`)?"""
        lx, ly, z = self.to_local(p)
        front = self.depth / 2 + margin + open_extra
        top = self.height + 0.3
        return -self.depth / 2 - margin <= lx <= front and abs(ly) <= self.width / 2 + margin and -0.02 <= z <= top


@dataclass(frozen=True)
class Layout:
    folder: Path
    robot_file: Path
    room: tuple[float, float, float, float]
    start: tuple[float, float, float]
    hub: tuple[float, float]
    furniture: dict[str, Furniture] = field(default_factory=dict)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def load_layout(folder: Path, locations: tuple[str, ...]) -> Layout:
    path = folder / "world.json"
    if not path.is_file():
        raise TemplateError(str(path), "", "a world.json describing the furniture (see robot_templates/README.md)")
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise TemplateError(str(path), f"line {e.lineno}", f"valid JSON ({e.msg})") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("furniture", {}), dict):
        raise TemplateError(str(path), "furniture", "an object of furniture pieces by location name")
    robot = raw.get("robot", "robot.json")
    if not isinstance(robot, str):
        raise TemplateError(str(path), "robot", f"the name of the robot's JSON file, not {robot!r}")
    pieces = {}
    for name, spec in raw.get("furniture", {}).items():
        pieces[name] = _furniture(path, name, spec)
    missing = [loc for loc in locations if loc not in pieces]
    if missing:
        raise TemplateError(str(path), "furniture", f"an entry for every location; missing {missing}")
    room = _numbers(path, "room", raw.get("room"), 4, "[x0, y0, x1, y1]", -COORD_LIMIT, COORD_LIMIT)
    start = _numbers(path, "start", raw.get("start"), 3, "[x, y, yaw]", -COORD_LIMIT, COORD_LIMIT)
    hub = _numbers(path, "hub", raw.get("hub"), 2, "[x, y]", -COORD_LIMIT, COORD_LIMIT)
    return Layout(folder, (folder / robot).resolve(), room, start, hub, pieces)


# Furniture sizes in metres (0 for a marker such as `home`): a negative size, NaN or 1e300 is a
# typo, and it would reach the physics.
SIZE_RANGE = (0.0, 20.0)
COORD_LIMIT = 100.0


def _furniture(path: Path, name: str, spec: dict) -> Furniture:
    if not isinstance(spec, dict):
        raise TemplateError(str(path), f"furniture.{name}", f"an object, not {type(spec).__name__}")
    kind = spec.get("type")
    if kind not in TYPES:
        raise TemplateError(str(path), f"furniture.{name}.type", f"one of {', '.join(TYPES)}, not {kind!r}")
    pose = _numbers(path, f"furniture.{name}.pose", spec.get("pose"), 3, "[x, y, yaw]", -COORD_LIMIT, COORD_LIMIT)
    size = _numbers(path, f"furniture.{name}.size", spec.get("size"), 3, "[width, depth, height] in metres",
                    *SIZE_RANGE)
    stand = None
    if "stand" in spec:
        stand = _numbers(path, f"furniture.{name}.stand", spec["stand"], 3, "[x, y, yaw]", -COORD_LIMIT, COORD_LIMIT)
    boxes, parts, region = BUILDERS[kind](*size)
    return Furniture(name, kind, pose, size, tuple(boxes), tuple(parts), region, stand)


def _numbers(path: Path, key: str, value, n: int, form: str, low: float, high: float) -> tuple[float, ...]:
    """`n` finite numbers within [low, high], or a TemplateError naming the file and the key."""
    ok = isinstance(value, list) and len(value) == n and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and low <= v <= high
        for v in value)
    if not ok:
        raise TemplateError(str(path), key, f"{n} numbers {form}, each from {low:g} to {high:g}, not {value!r}")
    return tuple(float(v) for v in value)


def _table(w, d, h):
    legs = [Box(f"leg{i}", (sx * (d / 2 - 0.05), sy * (w / 2 - 0.05), (h - 0.04) / 2), (0.025, 0.025, (h - 0.04) / 2),
                DARK_WOOD) for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])]
    top = Box("top", (0, 0, h - 0.02), (d / 2, w / 2, 0.02))
    return [top, *legs], [], Region((0, 0), (d / 2 - 0.06, w / 2 - 0.06), h)


def _counter(w, d, h):
    block = Box("block", (0, 0, h / 2), (d / 2, w / 2, h / 2), WHITE)
    return [block], [], Region((0, 0), (d / 2 - 0.06, w / 2 - 0.06), h)


def _shelf(w, d, h):
    boxes = [
        Box("back", (-d / 2 + 0.01, 0, (h + 0.4) / 2), (0.01, w / 2, (h + 0.4) / 2), DARK_WOOD),
        Box("side_l", (0, w / 2 - 0.01, h / 2), (d / 2, 0.01, h / 2), DARK_WOOD),
        Box("side_r", (0, -w / 2 + 0.01, h / 2), (d / 2, 0.01, h / 2), DARK_WOOD),
        Box("top", (0, 0, h - 0.015), (d / 2, w / 2 - 0.02, 0.015)),
        Box("middle", (0, 0, h / 2 - 0.015), (d / 2, w / 2 - 0.02, 0.015)),
    ]
    return boxes, [], Region((0.01, 0), (d / 2 - 0.07, w / 2 - 0.08), h)


def _carcass(w, d, h, floor):
    zc, hz = (floor + h) / 2, (h - floor) / 2
    return [
        Box("plinth", (0, 0, floor / 2), (d / 2, w / 2, floor / 2), WHITE),
        Box("side_l", (0, w / 2 - 0.01, zc), (d / 2, 0.01, hz), WHITE),
        Box("side_r", (0, -w / 2 + 0.01, zc), (d / 2, 0.01, hz), WHITE),
        Box("back", (-d / 2 + 0.01, 0, zc), (0.01, w / 2, hz), WHITE),
        Box("top", (0, 0, h - 0.01), (d / 2, w / 2, 0.01), WHITE),
    ]


def _cupboard(w, d, h):
    floor, zc, hz = 0.30, (0.30 + h) / 2, (h - 0.30) / 2
    door = Part(
        "door", "hinge", (d / 2 + 0.012, w / 2, 0.0), (0, 0, 1), (0.0, 1.9), 1.6,
        (Box("panel", (0, -w / 2, zc), (0.01, w / 2, hz), DARK_WOOD),
         Box("handle", (0.03, -w + 0.06, zc), (0.015, 0.01, 0.06), STEEL)),
        (0.03, -w + 0.06, zc),
    )
    return _carcass(w, d, h, floor), [door], Region((0, 0), (d / 2 - 0.08, w / 2 - 0.08), floor)


def _drawer(w, d, h):
    # A deep drawer, 25 cm under the carcass top: a bag of chips (22 cm) stands in it upright.
    # Its front rises 21 cm above its floor, as low as a shallow drawer's, so that the arm
    # reaching over it into the open drawer clears it; a fixed rail closes the carcass above.
    floor, top = h - 0.28, h - 0.07
    boxes = [*_carcass(w, d, h, 0.1), Box("front", (d / 2 - 0.01, 0, (0.1 + floor - 0.025) / 2),
                                          (0.01, w / 2, (floor - 0.125) / 2), WHITE),
             Box("rail", (d / 2 - 0.01, 0, (top - 0.02 + h) / 2), (0.01, w / 2 - 0.02, (h - top + 0.02) / 2), WHITE)]
    drawer = Part(
        "box", "slide", (0, 0, 0), (1, 0, 0), (0.0, 0.5), 0.45,
        (Box("floor", (0, 0, floor - 0.01), (d / 2 - 0.03, w / 2 - 0.03, 0.01), DARK_WOOD),
         Box("wall_b", (-(d / 2 - 0.04), 0, floor + 0.06), (0.01, w / 2 - 0.03, 0.06), DARK_WOOD),
         Box("wall_f", (d / 2 - 0.04, 0, floor + 0.06), (0.01, w / 2 - 0.03, 0.06), DARK_WOOD),
         Box("wall_l", (0, w / 2 - 0.04, floor + 0.06), (d / 2 - 0.03, 0.01, 0.06), DARK_WOOD),
         Box("wall_r", (0, -(w / 2 - 0.04), floor + 0.06), (d / 2 - 0.03, 0.01, 0.06), DARK_WOOD),
         # The front sits just outside the carcass and covers it up to the rail: no slit to see through.
         Box("front", (d / 2 + 0.022, 0, (floor - 0.02 + top) / 2), (0.01, w / 2 - 0.005, (top - floor + 0.02) / 2),
             WOOD),
         Box("handle", (d / 2 + 0.047, 0, floor + 0.08), (0.015, 0.01, 0.05), STEEL)),
        (d / 2 + 0.047, 0, floor + 0.08),
    )
    # Where objects go: the front part, which clears the carcass top when the drawer is open.
    # Across, the 17 cm palm reaching down must clear the side walls.
    return boxes, [drawer], Region((0.05, 0), (d / 2 - 0.13, w / 2 - 0.15), floor, "box")


def _bin(w, d, h):
    t = 0.01
    boxes = [
        Box("bottom", (0, 0, t), (d / 2, w / 2, t), STEEL),
        Box("wall_f", (d / 2 - t, 0, h / 2), (t, w / 2, h / 2), STEEL),
        Box("wall_b", (-d / 2 + t, 0, h / 2), (t, w / 2, h / 2), STEEL),
        Box("wall_l", (0, w / 2 - t, h / 2), (d / 2, t, h / 2), STEEL),
        Box("wall_r", (0, -w / 2 + t, h / 2), (d / 2, t, h / 2), STEEL),
    ]
    return boxes, [], Region((0, 0), (d / 2 - 0.06, w / 2 - 0.06), 2 * t, gap=0.005, depth=(-1.0, 1.0))


def _user(w, d, h):
    boxes = [
        Box("body", (-0.12, 0, 0.85), (0.1, 0.2, 0.85), (0.25, 0.35, 0.6, 1.0)),
        Box("head", (-0.12, 0, 1.78), (0.09, 0.08, 0.11), (0.9, 0.75, 0.6, 1.0)),
        Box("tray", (0.1, 0, h - 0.01), (0.1, w / 2, 0.01), (0.9, 0.75, 0.6, 1.0)),  # held out in front
    ]
    return boxes, [], Region((0.12, 0), (0.05, w / 2 - 0.05), h)


def _dock(w, d, h):
    return [Box("plate", (0, 0, 0.003), (d / 2, w / 2, 0.003), (0.2, 0.6, 0.3, 1.0), collide=False)], [], None


def _bowl(w, d, h):
    # A shallow bowl: its rim stands 2 cm above the bottom, so that what lies in it (a banana, a
    # granola bar) shows over the rim from across the room; a 4.4 cm rim hid them from the dock.
    r, t, rim = 0.17, 0.008, 0.036
    zw, hw = h + rim / 2, rim / 2
    boxes = [
        Box("stand", (0, 0, h / 2), (d / 2, w / 2, h / 2), WHITE),
        Box("bowl_bottom", (0, 0, h + t), (r, r, t), (0.9, 0.9, 0.95, 1.0)),
        *[Box(f"bowl_wall{i}", p, s, (0.9, 0.9, 0.95, 1.0)) for i, (p, s) in enumerate([
            ((r, 0, zw), (t, r, hw)), ((-r, 0, zw), (t, r, hw)),
            ((0, r, zw), (r, t, hw)), ((0, -r, zw), (r, t, hw))])],
    ]
    # The fingers close across the width: 4 cm to the side walls is room for them; along the depth
    # an object may reach to the wall. Reaching in level, the hand clears the near rim where the
    # grasp point is in the far half.
    return boxes, [], Region((0, 0), (r - 0.015, r - 0.04), h + 2 * t, gap=0.005, depth=(-1.0, -0.15))


BUILDERS = {"table": _table, "counter": _counter, "shelf": _shelf, "cupboard": _cupboard, "drawer": _drawer,
            "bin": _bin, "user": _user, "dock": _dock, "bowl": _bowl}
