"""Compile a MuJoCo model of one scene: the HSR URDF, the furniture and the objects.

MuJoCo's URDF import gives no actuators, cameras, lights or floor, so they are added here with
MjSpec from `robot.json`. Robot geoms do not collide in the physics: collision avoidance is the
planner's job (placo's hard constraints, the base path check), and a ghost arm cannot knock the
scene over when a trajectory is tracked imperfectly. Objects and furniture collide normally.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco

from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.sim.layout import Box, Furniture, Layout

FLOOR_RGBA = (0.78, 0.76, 0.72, 1.0)
WALL_RGBA = (0.93, 0.92, 0.88, 1.0)


@dataclass(frozen=True)
class RobotSpec:
    folder: Path
    raw: dict
    file: str = "robot.json"

    @property
    def urdf(self) -> Path:
        return self.folder / self.raw["urdf"]

    def __getattr__(self, key):
        try:
            return self.raw[key]
        except KeyError:
            raise AttributeError(key) from None


def _names(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, str) and x for x in v)


def _number(v, low: float = -math.inf, high: float = math.inf) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and low <= v <= high


def _positive(v) -> bool:
    return _number(v) and v > 0


def _mimic(v) -> bool:
    return isinstance(v, dict) and all(isinstance(k, str) and isinstance(s, list) and len(s) == 2
                                       and isinstance(s[0], str) and _number(s[1]) for k, s in v.items())


def _gripper(v) -> bool:
    return isinstance(v, dict) and isinstance(v.get("joint"), str) and _number(v.get("open")) \
        and _number(v.get("closed")) and _names(v.get("finger_bodies"))


def _camera(v) -> bool:
    return isinstance(v, dict) and isinstance(v.get("body"), str) and isinstance(v.get("quat"), list) \
        and len(v["quat"]) == 4 and all(_number(q) for q in v["quat"]) and any(v["quat"]) \
        and _number(v.get("fovy_deg"), 1, 179) and all(isinstance(v.get(k), int) and not isinstance(v.get(k), bool)
                                                       and 16 <= v[k] <= 4096 for k in ("width", "height")) \
        and _number(v.get("near", 0.1), 1e-4, 10) and v.get("near", 0.1) > 0


def _postures(v) -> bool:
    return isinstance(v, dict) and {"carry", "look", "reach"} <= set(v) and all(
        isinstance(p, dict) and all(isinstance(j, str) and _number(q) for j, q in p.items()) for p in v.values())


# robot.json's keys: what each must hold, checked when the file is read (a wrong type would
# otherwise surface deep inside MuJoCo or placo).
ROBOT_KEYS = {
    "urdf": (lambda v: isinstance(v, str) and bool(v), "the URDF's file name"),
    "base_joints": (_names, "a list of joint names"),
    "arm_joints": (_names, "a list of joint names"),
    "head_joints": (_names, "a list of joint names"),
    "gripper": (_gripper, 'an object {"joint", "open", "closed", "finger_bodies"}'),
    "grasp_frame": (lambda v: isinstance(v, str) and bool(v), "a frame name of the URDF"),
    "camera": (_camera, 'an object {"body", "quat": 4 numbers, "fovy_deg": 1-179, "width", "height": 16-4096, '
                        '"near": metres, the recorded frames\' near plane (optional, 0.1)}'),
    "gains": (lambda v: isinstance(v, dict) and bool(v) and all(isinstance(k, str) and _positive(g)
                                                                for k, g in v.items()),
              "an object of joint names to positive gains"),
}
OPTIONAL_KEYS = {
    "name": (lambda v: isinstance(v, str), "a name"),
    "mimic": (_mimic, 'an object of joint names to ["source joint", ratio]'),
    "hand_body": (lambda v: isinstance(v, str) and bool(v), "a body name of the URDF"),
    "collision_links": (_names, "a list of link names"),
    "postures": (_postures, 'an object with "carry", "look" and "reach", each of joint names to positions'),
    "base_radius": (_positive, "a positive number (metres)"),
    "base_speed": (_positive, "a positive number (metres a second)"),
    "yaw_speed": (_positive, "a positive number (radians a second)"),
}


def load_robot_spec(path: Path) -> RobotSpec:
    try:
        raw = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise TemplateError(str(path), "", f"a readable robot.json ({e})") from None
    if not isinstance(raw, dict):
        raise TemplateError(str(path), "", "a JSON object at the top level")
    for key in ROBOT_KEYS:
        if key not in raw:
            raise TemplateError(str(path), key, "this key (see robot_templates/hsr/README.md)")
    for key, (ok, expected) in {**ROBOT_KEYS, **OPTIONAL_KEYS}.items():
        if key in raw and not ok(raw[key]):
            raise TemplateError(str(path), key, f"{expected}, not {raw[key]!r}"[:300])
    if not (path.parent / raw["urdf"]).is_file():
        raise TemplateError(str(path), "urdf", f"the path of a URDF file beside it, not {raw['urdf']!r} "
                                               "(no such file)")
    return RobotSpec(path.parent, raw, path.name)


def check_names(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    """Every joint and body robot.json names is one of the URDF's, or a TemplateError naming the key."""
    joints = {j.name for j in spec.joints}
    bodies = {b.name for b in spec.bodies}
    named = [("base_joints", robot.base_joints, joints), ("arm_joints", robot.arm_joints, joints),
             ("head_joints", robot.head_joints, joints), ("gripper.joint", [robot.gripper["joint"]], joints),
             ("gains", list(robot.gains), joints), ("mimic", [*robot.raw.get("mimic", {})], joints),
             ("mimic", [src for src, _ in robot.raw.get("mimic", {}).values()], joints),
             ("postures", [j for p in robot.raw.get("postures", {}).values() for j in p], joints),
             ("camera.body", [robot.camera["body"]], bodies),
             ("gripper.finger_bodies", robot.gripper["finger_bodies"], bodies),
             ("hand_body", [robot.raw["hand_body"]] if "hand_body" in robot.raw else [], bodies)]
    for key, names, known in named:
        missing = [n for n in names if n not in known]
        if missing:
            raise TemplateError(str(robot.folder / robot.file), key,
                                f"names of the URDF's {'joints' if known is joints else 'bodies'}; "
                                f"{robot.urdf.name} has no {missing[0]!r}")


@dataclass(frozen=True)
class Placement:
    name: str  # instance name, e.g. apple_2
    shape: str
    size: tuple[float, ...]
    rgba: tuple[float, ...]
    pos: tuple[float, float, float]
    yaw: float = 0.0
    lying: bool = False  # capsules lie on their side


def yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def build_model(layout: Layout, robot: RobotSpec, objects: list[Placement], fast_render: bool = True) -> mujoco.MjModel:
    spec = build_spec(layout, robot, objects, fast_render)
    try:
        return spec.compile()
    except ValueError as e:  # what the URDF holds that MuJoCo cannot build (a zero mass, a bad joint)
        raise TemplateError(str(robot.urdf), "", f"a robot MuJoCo can build ({_first_line(e)})") from None


def urdf_spec(robot: RobotSpec) -> mujoco.MjSpec:
    """The robot's URDF as MuJoCo reads it, or a TemplateError naming the file."""
    try:
        spec = mujoco.MjSpec.from_file(str(robot.urdf))
    except ValueError as e:
        raise TemplateError(str(robot.urdf), "", f"a URDF MuJoCo can read ({_first_line(e)})") from None
    check_names(spec, robot)
    return spec


def _first_line(e: Exception) -> str:
    return " ".join(str(e).split())[:200]


def build_spec(layout: Layout, robot: RobotSpec, objects: list[Placement], fast_render: bool = True) -> mujoco.MjSpec:
    """The whole scene as an MjSpec: the URDF robot plus what MuJoCo's URDF import leaves out."""
    spec = urdf_spec(robot)
    spec.option.timestep = 0.004
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if fast_render:  # shadows and multisampling off: about 5 ms a frame instead of 75
        spec.visual.quality.shadowsize = 0
        spec.visual.quality.offsamples = 0
    spec.visual.global_.offwidth = max(640, robot.camera["width"])
    spec.visual.global_.offheight = max(480, robot.camera["height"])
    _robot_extras(spec, robot)
    _room(spec, layout)
    for piece in layout.furniture.values():
        _furniture(spec, piece)
    for obj in objects:
        _object(spec, obj, robot.hand_body)
    return spec


def _robot_extras(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0  # otherwise position control sags the arm by about 3 cm
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 0, 0
    cam = robot.camera
    spec.body(cam["body"]).add_camera(name="head_rgbd", quat=cam["quat"], fovy=cam["fovy_deg"])
    for joint, kp in robot.gains.items():
        act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, dampratio=1.0)  # critically damped at the compiled joint inertia
        j = spec.joint(joint)
        if j.range[1] > j.range[0]:
            act.ctrlrange = j.range
            act.ctrllimited = True
    for joint in spec.joints:
        joint.armature = 0.01
        joint.damping = [2.0 if joint.name.startswith(("base", "arm_lift", "torso")) else 0.2, 0, 0]


def _room(spec: mujoco.MjSpec, layout: Layout) -> None:
    x0, y0, x1, y1 = layout.room
    w = spec.worldbody
    w.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], rgba=FLOOR_RGBA,
               pos=[(x0 + x1) / 2, (y0 + y1) / 2, 0])
    for name, pos, half in [
        ("wall_n", ((x0 + x1) / 2, y1 + 0.05, 1.2), ((x1 - x0) / 2, 0.05, 1.2)),
        ("wall_s", ((x0 + x1) / 2, y0 - 0.05, 1.2), ((x1 - x0) / 2, 0.05, 1.2)),
        ("wall_e", (x1 + 0.05, (y0 + y1) / 2, 1.2), (0.05, (y1 - y0) / 2, 1.2)),
        ("wall_w", (x0 - 0.05, (y0 + y1) / 2, 1.2), (0.05, (y1 - y0) / 2, 1.2)),
    ]:
        w.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=pos, rgba=WALL_RGBA)
    w.add_light(name="sun", pos=[(x0 + x1) / 2, (y0 + y1) / 2, 4.0], dir=[0, 0, -1],
                type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7], castshadow=False)
    w.add_light(name="fill", pos=[x0, y0, 3.0], dir=[1, 1, -1], diffuse=[0.3, 0.3, 0.3], castshadow=False)


def _box_geom(parent, prefix: str, box: Box, pos, quat) -> None:
    g = parent.add_geom(name=f"{prefix}/{box.name}", type=mujoco.mjtGeom.mjGEOM_BOX, size=box.half,
                        pos=pos, quat=quat, rgba=box.rgba, friction=[1.0, 0.01, 0.001])
    if not box.collide:
        g.contype, g.conaffinity = 0, 0


def _furniture(spec: mujoco.MjSpec, piece: Furniture) -> None:
    quat = yaw_quat(piece.pose[2])
    for box in piece.boxes:
        _box_geom(spec.worldbody, piece.name, box, piece.to_world(box.pos), quat)
    for part in piece.parts:
        body = spec.worldbody.add_body(name=f"{piece.name}_{part.name}", pos=piece.to_world(part.anchor), quat=quat)
        jtype = mujoco.mjtJoint.mjJNT_HINGE if part.joint == "hinge" else mujoco.mjtJoint.mjJNT_SLIDE
        body.add_joint(name=f"{piece.name}_{part.name}", type=jtype, axis=part.axis, range=part.range,
                       damping=[5.0, 0, 0], armature=0.05)
        for box in part.boxes:
            _box_geom(body, f"{piece.name}_{part.name}", box, box.pos, [1, 0, 0, 0])
        body.mass, body.inertia = 2.0, [0.1, 0.1, 0.1]
        body.explicitinertial = True
        act = spec.add_actuator(name=f"{piece.name}_{part.name}", target=f"{piece.name}_{part.name}",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=200.0, kv=60.0)


def _object(spec: mujoco.MjSpec, obj: Placement, hand: str) -> None:
    body = spec.worldbody.add_body(name=obj.name, pos=obj.pos, quat=yaw_quat(obj.yaw))
    body.add_freejoint(name=obj.name)
    s = obj.size
    if obj.shape == "sphere":
        kind, size, quat = mujoco.mjtGeom.mjGEOM_SPHERE, [s[0], 0, 0], [1, 0, 0, 0]
    elif obj.shape == "capsule":
        kind, size = mujoco.mjtGeom.mjGEOM_CAPSULE, [s[0], s[1], 0]
        quat = [math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0] if obj.lying else [1, 0, 0, 0]
    elif obj.shape == "cylinder":
        kind, size, quat = mujoco.mjtGeom.mjGEOM_CYLINDER, [s[0], s[1], 0], [1, 0, 0, 0]
    else:
        kind, size, quat = mujoco.mjtGeom.mjGEOM_BOX, list(s), [1, 0, 0, 0]
    # Rolling friction keeps spheres from rolling off a table after a small nudge.
    body.add_geom(name=obj.name, type=kind, size=size, quat=quat, rgba=obj.rgba, mass=0.15,
                  condim=6, friction=[1.2, 0.02, 0.002])
    spec.add_equality(name=f"grasp/{obj.name}", type=mujoco.mjtEq.mjEQ_WELD, name1=hand, name2=obj.name,
                      objtype=mujoco.mjtObj.mjOBJ_BODY, active=False)


def rest_height(obj: Placement) -> float:
    """Centre height above the support for an upright object."""
    if obj.shape == "sphere":
        return obj.size[0]
    if obj.shape == "capsule":
        return obj.size[0] if obj.lying else obj.size[0] + obj.size[1]
    return obj.size[-1] if obj.shape == "box" else obj.size[1]


