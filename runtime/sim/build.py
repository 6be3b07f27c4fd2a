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

from runtime.errors import TemplateError
from runtime.sim.layout import Box, Furniture, Layout

FLOOR_RGBA = (0.78, 0.76, 0.72, 1.0)
WALL_RGBA = (0.93, 0.92, 0.88, 1.0)


@dataclass(frozen=True)
class RobotSpec:
    folder: Path
    raw: dict

    @property
    def urdf(self) -> Path:
        return self.folder / self.raw["urdf"]

    def __getattr__(self, key):
        try:
            return self.raw[key]
        except KeyError:
            raise AttributeError(key) from None


def load_robot_spec(path: Path) -> RobotSpec:
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise TemplateError(str(path), "", f"a readable robot.json ({e})") from None
    if not isinstance(raw, dict):
        raise TemplateError(str(path), "", "a JSON object at the top level")
    for key in ("urdf", "base_joints", "arm_joints", "head_joints", "gripper", "grasp_frame", "camera", "gains"):
        if key not in raw:
            raise TemplateError(str(path), key, "this key (see robot_templates/hsr/README.md)")
    if not isinstance(raw["urdf"], str) or not (path.parent / raw["urdf"]).is_file():
        raise TemplateError(str(path), "urdf", f"the path of a URDF file beside it, not {raw['urdf']!r} "
                                               "(no such file)")
    return RobotSpec(path.parent, raw)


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
    return build_spec(layout, robot, objects, fast_render).compile()


def build_spec(layout: Layout, robot: RobotSpec, objects: list[Placement], fast_render: bool = True) -> mujoco.MjSpec:
    """The whole scene as an MjSpec: the URDF robot plus what MuJoCo's URDF import leaves out."""
    spec = mujoco.MjSpec.from_file(str(robot.urdf))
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


