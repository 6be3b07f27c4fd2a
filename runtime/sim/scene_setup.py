"""Where the objects go: an explicit scene file, or one generated from a seed.

Scene files are the same JSON the symbolic world reads (objects with their locations and
`hidden`/`unreachable` flags, the robot's start and what it holds, open containers, faults).
Here the flags become geometry: an unreachable object stands at the back of its surface (the back
of the high shelf), a hidden one stands behind a screen that blocks the camera's line of sight
from the start pose. Whether the robot can then see or reach it is up to vision and placo.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace

from inteliplan.runtime.errors import DataError, closest, line_of
from inteliplan.runtime.sim.build import Placement, load_robot_spec, rest_height
from inteliplan.runtime.sim.feasibility import Reachability, grasp_target
from inteliplan.runtime.sim.layout import Box, Furniture, Layout, load_layout
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import Template

SCREEN = (0.02, 0.09, 0.16)  # half sizes of the box that hides an object: 18 cm wide, 32 cm tall
ROOMY = 0.05  # m between two objects beyond which more room does not make a spot better


@dataclass
class SceneSetup:
    placements: list[Placement]
    layout: Layout  # with the screens added as furniture
    start: tuple[float, float, float]
    at: str
    holding: str | None = None
    open: tuple[str, ...] = ()
    faults: dict[str, str] = field(default_factory=dict)


def object_radius(p: Placement) -> float:
    if p.shape == "box":
        return math.hypot(p.size[0], p.size[1])
    if p.shape == "capsule" and p.lying:
        return p.size[0] + p.size[1]
    return p.size[0]


def _halves(p: Placement) -> tuple[float, float] | None:
    """Half the footprint along the object's own x and y, for a box or a lying capsule (which
    lies along its x); None for a round thing."""
    if p.shape == "box":
        return p.size[0], p.size[1]
    if p.shape == "capsule" and p.lying:
        return p.size[0] + p.size[1], p.size[0]
    return None


def footprint(p: Placement) -> list[tuple[float, float, float]]:
    """The object's footprint on its support as circles (x, y, r): one for a round thing, a row
    along a long box or a lying capsule, whose one bounding circle would claim twice the room
    it takes (a granola bar and an apple would not fit in the bowl together)."""
    halves = _halves(p)
    if halves is None:
        return [(p.pos[0], p.pos[1], object_radius(p))]
    a, b = halves
    axis, long, short = p.yaw + (0.0 if a >= b else math.pi / 2), max(a, b), min(a, b)
    n = max(1, math.ceil(long / short - 1e-9))
    seg = 2 * long / n
    r = math.hypot(short, seg / 2)  # each circle covers its piece of the rectangle
    c, s = math.cos(axis), math.sin(axis)
    return [(p.pos[0] + t * c, p.pos[1] + t * s, r) for t in (-long + seg * (i + 0.5) for i in range(n))]


def _half_extent(p: Placement, yaw: float) -> tuple[float, float]:
    """Half the object's extent along the support's depth and width, turned by `yaw` on it."""
    a, b = _halves(p) or (p.size[0], p.size[0])
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return c * a + s * b, s * a + c * b


def clearance(a: Placement, b: Placement) -> float:
    """The free space between two footprints (negative where they overlap)."""
    return _clearance(footprint(a), footprint(b))


def _clearance(fa: list[tuple[float, float, float]], fb: list[tuple[float, float, float]]) -> float:
    return min(math.dist(pa[:2], pb[:2]) - pa[2] - pb[2] for pa in fa for pb in fb)


def setup_scene(raw: dict, template: Template, layout: Layout, path: str, seed: int = 0) -> SceneSetup:
    rng = random.Random(seed)
    robot = raw.get("robot", {})
    at = robot.get("at", template.home)
    if at not in layout.furniture:
        raise DataError(path, line_of(path, at), f"robot.at to be a {template.name} location, "
                        f"not {at!r}{closest(at, template.locations)}")
    start = layout.furniture[at].stand_pose() if at != template.home else layout.start
    placed: list[Placement] = []
    screens: dict[str, Furniture] = {}
    hidden: set[str] = set()
    for i, o in enumerate(raw.get("objects", [])):
        name, where = str(o.get("name")), o.get("at")
        if base_name(name) not in template.objects:
            raise DataError(path, line_of(path, name), f"objects[{i}].name to be a {template.name} object, "
                            f"not {name!r}{closest(name, template.objects)}")
        if where not in layout.furniture or layout.furniture[where].region is None:
            raise DataError(path, line_of(path, where), f"objects[{i}].at to be a {template.name} location with a "
                            f"surface, not {where!r}{closest(where, template.locations)}")
        p, screen = _checked_spot(template, layout, where, name, placed, rng, o, start, hidden)
        if p is None:
            raise DataError(path, line_of(path, name), f"objects[{i}] to fit on {where}, "
                            + ("out of reach" if o.get("unreachable") else "within reach")
                            + (" and out of sight" if o.get("hidden") else ""))
        placed.append(p)
        if screen is not None:
            screens[screen.name] = screen
            hidden.add(name)
    holding = robot.get("holding")
    if holding and base_name(holding) not in template.objects:
        raise DataError(path, line_of(path, holding), f"robot.holding to be a {template.name} object, "
                        f"not {holding!r}{closest(holding, template.objects)}")
    if holding:
        spec = template.objects[base_name(holding)]
        placed.append(Placement(holding, spec.shape, spec.size, spec.rgba, (start[0], start[1], 0.1)))
    opened = tuple(raw.get("open", []))
    for c in opened:
        if c not in template.containers:
            raise DataError(path, line_of(path, c), f"open to list containers of {template.name}, not {c!r}")
    layout = replace(layout, furniture={**layout.furniture, **screens})
    return SceneSetup(placed, layout, start, at, holding, opened, dict(raw.get("faults", {})))


def _checked_spot(template, layout, where, name, placed, rng, flags, start, hidden):
    """A spot whose reachability is what the scene says, checked with placo, and for a hidden
    object a screen that stands on the surface and leaves the approach free. An object the
    scene does not hide neither stands behind another one nor hides one, as the head camera
    sees them from the start pose (an apple straight behind a can was "not seen")."""
    piece = layout.furniture[where]
    want = not flags.get("unreachable")
    for attempt in range(30):
        p = find_spot(template, piece, name, placed, rng, back=not want)
        if p is None:
            return None, None
        # The last tries take any spot: a crowded surface may have no clear one.
        if not flags.get("hidden") and attempt < 25 and _in_line(p, [q for q in placed if q.name not in hidden], start):
            continue
        # The screen stands on the line of sight from the start pose; further from the object it
        # still hides it (the camera is far) and leaves the arm's approach from the front free.
        screen = _screen(f"screen_{name}", p, start, 0.1 + 0.1 * (attempt % 3)) if flags.get("hidden") else None
        if screen is not None and not _on_surface(piece, screen):
            continue
        if piece.parts or _reachable(layout, piece, p, screen) == want:
            return p, screen  # inside a container reach depends on its opening: not checked here
    return None, None


def _in_line(p: Placement, others: list[Placement], start) -> bool:
    """Does `p` stand behind one of `others`, or in front of one, on the floor plan seen from
    the start pose? Heights are ignored: the camera looks down, so this errs toward a spot
    clear of them all."""
    return any(_covers(a, b, start) for q in others for a, b in ((q, p), (p, q)))


def _covers(front: Placement, back: Placement, start) -> bool:
    bx, by = back.pos[0] - start[0], back.pos[1] - start[1]
    fx, fy = front.pos[0] - start[0], front.pos[1] - start[1]
    dist = math.hypot(bx, by) or 1.0
    along = (fx * bx + fy * by) / dist
    across = abs(fx * by - fy * bx) / dist
    return 0 < along < dist and across < object_radius(front) + object_radius(back)


def _on_surface(piece: Furniture, screen: Furniture) -> bool:
    (cx, cy), (hx, hy) = piece.region.center, piece.region.half
    lx, ly, _ = piece.to_local((screen.pose[0], screen.pose[1], 0.0))
    return abs(lx - cx) <= hx and abs(ly - cy) <= hy


_REACH: dict[tuple, Reachability] = {}  # built once per layout: loading placo takes ~20 ms


def _reachable(layout: Layout, piece: Furniture, p: Placement, screen: Furniture | None) -> bool:
    if screen is not None:
        layout = replace(layout, furniture={**layout.furniture, screen.name: screen})
    key = (layout.folder, tuple(sorted(layout.furniture)), screen.pose if screen else None)
    if key not in _REACH:
        if len(_REACH) > 8:
            _REACH.clear()
        _REACH[key] = Reachability(layout, load_robot_spec(layout.robot_file))
    target, down = grasp_target(piece, p.pos)
    return _REACH[key].query(target, piece.stand_pose()[2], {}, down, piece).ok  # its path checked too


def find_spot(template: Template, piece: Furniture, name: str, placed: list[Placement], rng: random.Random,
          back: bool, spread: bool = False) -> Placement | None:
    """A free spot for the object on the piece's region. `spread` takes the freest of many
    candidates instead of the first, so that a small surface (the person's tray) fits several."""
    spots = free_spots(template, piece, name, placed, rng, back, spread)
    return spots[0] if spots else None


def free_spots(template: Template, piece: Furniture, name: str, placed: list[Placement], rng: random.Random,
               back: bool, spread: bool = False) -> list[Placement]:
    """Free spots for the object on the piece's region, the freest first with `spread`: the arm
    may reach one but not another (the bowl's rim is in the way of its far side)."""
    spec = template.objects[base_name(name)]
    region = piece.region
    probe = Placement(name, spec.shape, spec.size, spec.rgba, (0, 0, 0), lying=spec.shape == "capsule")
    if not fits(probe, piece):
        return []
    # Boxes turn their thin side to the gripper, which closes along the surface's width.
    yaw = piece.pose[2] + (math.pi / 2 if spec.shape == "box" and spec.size[0] > spec.size[1] else 0.0)
    probe = replace(probe, yaw=yaw)
    rx, ry = _half_extent(probe, yaw - piece.pose[2])
    (cx, cy), (hx, hy) = region.center, region.half
    # Reachable objects stand in the region's depth band, "back" ones on the rearmost strip.
    lo, hi = region.depth
    x_lo, x_hi = (max(cx + lo * hx, cx - hx + rx), min(cx + hi * hx, cx + hx - rx))
    if back:
        x_lo, x_hi = cx - hx, cx - hx + 0.06
    part = next((pt for pt in piece.parts if pt.name == region.part), None)
    offset = part.anchor if part else (0.0, 0.0, 0.0)
    others = [footprint(q) for q in placed]  # once, not for each of the 200 candidates
    free = []
    for _ in range(200):
        lx, ly = rng.uniform(x_lo, max(x_lo, x_hi)), rng.uniform(cy - hy + ry, cy + hy - ry)
        x, y, _ = piece.to_world((lx + offset[0], ly + offset[1], 0.0))
        here = footprint(replace(probe, pos=(x, y, 0.0)))
        gap = min([_clearance(here, f) for f in others] + [1.0])
        if gap > region.gap:
            # Room enough, then the middle of the band: near the rim of a shallow container a
            # tall object tips over.
            free.append((min(gap, ROOMY), -math.hypot(lx - (x_lo + x_hi) / 2, ly - cy), x, y))
            if not spread:
                break
    z = region.z + offset[2] + rest_height(probe) + 0.002
    spots: list[tuple[float, float]] = []
    for *_, x, y in sorted(free, reverse=True):  # the best first, each 4 cm from the ones before
        if all(math.dist((x, y), q) > 0.04 for q in spots):
            spots.append((x, y))
    return [replace(probe, pos=(x, y, z)) for x, y in spots]


def fits(p: Placement, piece: Furniture) -> bool:
    """Does the object stand upright under the container's ceiling (a drawer's is 25 cm high)?"""
    if piece.type not in ("cupboard", "drawer"):
        return True
    return 2 * rest_height(p) <= piece.height - 0.03 - piece.region.z


def object_fits(template: Template, layout: Layout, name: str, location: str) -> bool:
    spec = template.objects[base_name(name)]
    return fits(Placement(name, spec.shape, spec.size, spec.rgba, (0, 0, 0), lying=spec.shape == "capsule"),
                layout.furniture[location])


def _screen(name: str, target: Placement, start, gap: float) -> Furniture:
    """A tall box on the line from the start pose to the object, `gap` in front of it."""
    dx, dy = start[0] - target.pos[0], start[1] - target.pos[1]
    d = math.hypot(dx, dy) or 1.0
    gap += object_radius(target)
    x, y = target.pos[0] + gap * dx / d, target.pos[1] + gap * dy / d
    z0 = target.pos[2] - rest_height(target)
    box = Box("box", (0.0, 0.0, z0 + SCREEN[2]), SCREEN, (0.3, 0.3, 0.75, 1.0))
    return Furniture(name, "screen", (x, y, math.atan2(dy, dx)), (2 * SCREEN[1], 2 * SCREEN[0], z0 + 2 * SCREEN[2]),
                     (box,))


def generate_scene(template: Template, seed: int, n_objects: int = 4, n_distractors: int = 2) -> dict:
    """A scene file from a seed: which objects, where, plus distractors (held-out objects), one
    hidden inside a closed container, one at the back of the highest surface, and duplicates."""
    rng = random.Random(seed)
    surfaces = [s for s in template.surfaces]
    highest = max(surfaces, key=lambda s: template.locations[s].height or 0.0)
    objects = []
    for name in rng.sample(template.objects_where(True), n_objects):
        objects.append({"name": name, "at": rng.choice(surfaces)})
    for name in rng.sample(template.objects_where(False), n_distractors):
        objects.append({"name": name, "at": rng.choice(surfaces)})
    layout = load_layout(template.folder, tuple(template.locations))
    fitting = [c for c in template.containers if object_fits(template, layout, objects[0]["name"], c)]
    if fitting and rng.random() < 0.6:
        objects[0]["at"] = rng.choice(fitting)  # hidden: the container starts closed
    if rng.random() < 0.5 and (template.locations[highest].height or 0) >= 1.0:
        objects[1] |= {"at": highest, "unreachable": True}  # the back of the high shelf
    if rng.random() < 0.5:
        twin = objects[2]  # instances are named as in the training data: apple_1, apple_2
        objects.append({"name": f"{twin['name']}_2", "at": rng.choice([twin["at"], rng.choice(surfaces)])})
        twin["name"] += "_1"
    return {"seed": seed, "robot": {"at": template.home, "holding": None}, "objects": objects, "open": []}
