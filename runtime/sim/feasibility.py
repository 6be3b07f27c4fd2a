"""Whole-body reachability with placo: can the grasp frame reach a pre-grasp and a grasp pose?

The same URDF that MuJoCo compiles is loaded into placo with the furniture added as fixed links
(doors and drawers as joints set to their current opening), so collisions are checked by
pinocchio/coal against exactly the boxes the physics uses. A query seeds the base analytically
in front of the target for a few approach directions (the base-placement search), then iterates
placo's QP with joint and velocity limits and a hard collision constraint until the residual is
under 5 mm. The answer carries a reason and the joint solution, which the skills execute.
"""

from __future__ import annotations

import json
import math
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import placo

from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.sim.build import RobotSpec
from inteliplan.runtime.sim.layout import Furniture, Layout

TOLERANCE = 0.005  # m: the residual at which a solve counts as reached
MAX_HEIGHT = 1.6  # above this no posture of the HSR gets the hand there (facts table)
# The grasp frame is at most 0.70 m ahead of the base centre (arm horizontal) and the base cannot
# come closer than its 0.225 m radius to a front edge, so nothing deeper than ~0.48 m behind the
# edge is reachable from the front (the facts table measured 0.47 m). Checked before any solve.
MAX_DEPTH = 0.50
ITERATIONS = 10
# rad around the direction from the stand pose: the base-placement search. The wide pair reaches
# past a screen beside the object (a fetch behind one failed at +-0.45 alone, tests/runtime/sim).
APPROACHES = (0.0, 0.45, -0.45, 0.9, -0.9)
PREGRASP = 0.10  # m back along the approach
# Hand postures tried, as arm joints; each gives the seed's hand orientation and base offset.
POSTURES = {
    "level": {"arm_flex_joint": -1.57, "wrist_flex_joint": 0.0},  # hand level, arm horizontal
    "pitched": {"arm_flex_joint": -1.1, "wrist_flex_joint": -1.0},  # arm raised, hand 30 deg down
    "high": {"arm_flex_joint": -0.5, "wrist_flex_joint": -1.07},  # arm up, hand level: shelves
    "down": {"arm_flex_joint": -1.57, "wrist_flex_joint": -1.57},  # from above, into a drawer or bin
}


@dataclass(frozen=True)
class Reach:
    ok: bool
    reason: str = ""
    pregrasp: dict[str, float] = field(default_factory=dict)  # joint -> value, base included
    grasp: dict[str, float] = field(default_factory=dict)
    approach: tuple[float, float, float] = (1.0, 0.0, 0.0)
    posture: str = ""  # the seed posture it was solved from: level, pitched, high or down


def grasp_target(piece: Furniture, position) -> tuple[list[float], bool]:
    """Where the grasp frame goes for an object at `position` on `piece`, and whether from above.

    The fingers close higher up on small objects, so that the palm stays clear of the support.
    """
    down = piece.type in ("drawer", "bin")
    target = [float(c) for c in position]
    target[2] = max(target[2], piece.region.z + (0.045 if down else 0.035))
    return target, down


def scene_urdf(layout: Layout, robot: RobotSpec) -> tuple[str, list[str], list[str]]:
    """The robot URDF plus one link per furniture box; returns (urdf, furniture links, part joints)."""
    try:
        root = ET.parse(robot.urdf).getroot()
    except ET.ParseError as e:
        raise TemplateError(str(robot.urdf), "", f"well-formed URDF XML ({e})") from None
    for child in list(root):
        if child.tag == "mujoco":
            root.remove(child)
    links, joints = [], []
    for piece in layout.furniture.values():
        x, y, yaw = piece.pose
        for box in piece.boxes:
            if box.collide:
                links.append(_box_link(root, f"{piece.name}__{box.name}", box, "world", piece.to_world(box.pos), yaw))
        for part in piece.parts:
            name = f"{piece.name}_{part.name}"
            link = ET.SubElement(root, "link", name=name)
            _inertial(link)
            j = ET.SubElement(root, "joint", name=name, type="revolute" if part.joint == "hinge" else "prismatic")
            ET.SubElement(j, "parent", link="world")
            ET.SubElement(j, "child", link=name)
            ET.SubElement(j, "origin", xyz=_v(piece.to_world(part.anchor)), rpy=f"0 0 {yaw}")
            ET.SubElement(j, "axis", xyz=_v(part.axis))
            ET.SubElement(j, "limit", lower=str(part.range[0]), upper=str(part.range[1]), effort="10", velocity="1")
            joints.append(name)
            for box in part.boxes:
                links.append(_box_link(root, f"{name}__{box.name}", box, name, box.pos, 0.0))
    return ET.tostring(root, encoding="unicode"), links, joints


def _v(p) -> str:
    return " ".join(f"{float(c):.6f}" for c in p)


def _inertial(link) -> None:
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value="0.1")
    ET.SubElement(inertial, "inertia", ixx="0.001", iyy="0.001", izz="0.001", ixy="0", ixz="0", iyz="0")


def _box_link(root, name, box, parent, pos, yaw) -> str:
    link = ET.SubElement(root, "link", name=name)
    _inertial(link)
    col = ET.SubElement(link, "collision")
    ET.SubElement(ET.SubElement(col, "geometry"), "box", size=_v(2 * h for h in box.half))
    j = ET.SubElement(root, "joint", name=f"{name}__joint", type="fixed")
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=name)
    ET.SubElement(j, "origin", xyz=_v(pos), rpy=f"0 0 {yaw}")
    return name


def rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


class Reachability:
    """Whole-body IK queries against one scene's furniture."""

    def __init__(self, layout: Layout, robot: RobotSpec):
        urdf, links, self.part_joints = scene_urdf(layout, robot)
        # placo reads files only; they are parsed here and not needed afterwards
        with tempfile.TemporaryDirectory(prefix="inteliplan-placo-") as name:
            tmp = Path(name)
            (tmp / "scene.urdf").write_text(urdf)
            pairs = [[a, b] for a in robot.collision_links for b in links]
            (tmp / "pairs.json").write_text(json.dumps(pairs))
            self.robot = placo.RobotWrapper(str(tmp / "scene.urdf"), placo.Flags.ignore_collisions)
            self.robot.load_collision_pairs(str(tmp / "pairs.json"))
        self.spec = robot
        self.links = links
        self.free = [*robot.base_joints, *robot.arm_joints]
        self.posture = dict(robot.postures["reach"])
        self.solver, self.task = self._solver()
        self.seeds = {name: self._grasp_frame_at(q) for name, q in POSTURES.items()}

    def _solver(self):
        s = placo.KinematicsSolver(self.robot)
        s.mask_fbase(True)
        for j in self.robot.joint_names():
            if j not in self.free:
                s.mask_dof(j)
        s.enable_joint_limits(True)
        s.enable_velocity_limits(True)  # bounded steps: an unbounded one drives the base through furniture
        s.dt = 0.1
        task = s.add_frame_task(self.spec.grasp_frame, np.eye(4))
        task.configure("grasp", "soft", 1.0, 0.3)
        posture = s.add_joints_task()
        posture.set_joints(self.posture)
        posture.configure("posture", "soft", 1e-3)
        s.add_regularization_task(1e-4)
        c = s.add_avoid_self_collisions_constraint()  # the robot-furniture pairs loaded above
        c.configure("collisions", "hard")
        c.self_collisions_margin = 0.005
        c.self_collisions_trigger = 0.06
        return s, task

    def _grasp_frame_at(self, joints: dict[str, float]) -> tuple[dict[str, float], np.ndarray]:
        """The grasp frame in the base frame for a posture at zero lift: (posture, 4x4)."""
        q = {j: 0.0 for j in self.free} | joints
        self.set_config(q)
        return q, self.robot.get_T_world_frame(self.spec.grasp_frame).copy()

    def set_config(self, q: dict[str, float], parts: dict[str, float] | None = None) -> None:
        g = self.spec.gripper
        for j in (g["joint"], *[m for m, (src, _) in self.spec.mimic.items() if src == g["joint"]]):
            self.robot.set_joint(j, g["open"])  # plans assume the open hand, the widest it gets
        for j, v in q.items():
            self.robot.set_joint(j, v)
        for j, v in (parts or {}).items():
            self.robot.set_joint(j, v)
        self.robot.update_kinematics()

    def config(self) -> dict[str, float]:
        return {j: float(self.robot.get_joint(j)) for j in self.free}

    def clearance(self) -> tuple[float, str]:
        """The smallest robot-furniture distance in the current configuration, and what it is to."""
        best, what = math.inf, ""
        names = [g.name for g in self.robot.collision_model.geometryObjects]
        for d in self.robot.distances():
            if d.min_distance < best:
                best, what = d.min_distance, names[d.objB] if names[d.objA][:-2] in self._robot_links else names[d.objA]
        return best, what.rsplit("_", 1)[0].split("__")[0]

    @property
    def _robot_links(self) -> set[str]:
        return set(self.spec.collision_links)

    # --- queries -----------------------------------------------------------------------------
    def query(self, target, toward: float, parts: dict[str, float], down: bool = False,
              support: Furniture | None = None, prefer: str = "") -> Reach:
        """Reach `target` (the grasp frame, world) with the base facing about heading `toward`.

        `down` approaches from above (into a drawer or a bin); otherwise level or pitched down.
        `support` is the furniture the target stands on, for the quick geometric rejections;
        `prefer` tries that posture first (place with the hand as it grasped, so the object stays upright).
        """
        p = np.asarray(target, dtype=float)
        if p[2] > MAX_HEIGHT:
            return Reach(False, f"too high ({p[2]:.2f} m)")
        why = self._quick_reject(p, parts, down, support) if support is not None else ""
        if why:
            return Reach(False, why)
        reasons = []
        for posture in sorted(self._postures(p[2], down), key=lambda n: n != prefer):
            for delta in APPROACHES:
                yaw = math.remainder(toward + delta, 2 * math.pi)
                seed, T = self._seed(p, yaw, posture)
                ok, why = self._solve(T, seed, parts)
                if ok:
                    grasp_q = self.config()
                    pre_q, why = self._pregrasp(grasp_q, posture, parts)
                    if pre_q:
                        reach = Reach(True, "", pre_q, grasp_q, tuple(float(c) for c in T[:3, 2]), posture)
                        # What the skill will drive must be clear too, or the next base placement
                        # is tried: a screen beside the object let the grasp pose pass and then
                        # blocked the arm unfolding on the way in ("the path hits the screen").
                        ok, why = self.waypoints_clear(approach_waypoints(self.spec, reach)[1], parts)
                        if ok:
                            return reach
                reasons.append(why)
        return Reach(False, _worst(reasons))

    def _quick_reject(self, p, parts, down: bool, support: Furniture) -> str:
        lx = support.to_local(p)[0]
        for part in support.parts:
            if parts.get(f"{support.name}_{part.name}", 0.0) < 0.5 * part.open and lx < support.depth / 2:
                return f"inside the closed {support.name}"
        if not down and support.depth / 2 - lx > MAX_DEPTH:
            return f"too far behind the front of the {support.name} ({support.depth / 2 - lx:.2f} m)"
        return ""

    def _postures(self, z: float, down: bool) -> list[str]:
        """The postures whose exact seed needs a lift within limits, nearest first."""
        names = ("down",) if down else ("level", "pitched", "high")
        need = {n: z - self.seeds[n][1][2, 3] for n in names}
        inside = [n for n in names if 0.0 <= need[n] <= 0.69]
        return inside or [min(names, key=lambda n: abs(np.clip(need[n], 0, 0.69) - need[n]))]

    def _seed(self, p, yaw: float, posture: str) -> tuple[dict[str, float], np.ndarray]:
        """An exact whole-body seed: the base placed so that the posture's grasp frame lands on p."""
        q, T0 = self.seeds[posture]
        Rz = rz(yaw)
        off = Rz @ T0[:3, 3]
        lift = float(np.clip(p[2] - off[2], 0.0, 0.69))
        bx, by, byaw = self.spec.base_joints
        seed = q | {"arm_lift_joint": lift, bx: float(p[0] - off[0]), by: float(p[1] - off[1]), byaw: yaw}
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rz @ T0[:3, :3], p
        return seed, T

    def _pregrasp(self, grasp_q: dict[str, float], posture: str, parts):
        """The pre-grasp is the grasp posture moved rigidly back: the base backs off along its
        heading (or the lift rises, from above), so the final approach is a straight line."""
        bx, by, byaw = self.spec.base_joints
        if posture.startswith("down"):
            q = grasp_q | {"arm_lift_joint": min(0.69, grasp_q["arm_lift_joint"] + PREGRASP)}
        else:
            c, s = math.cos(grasp_q[byaw]), math.sin(grasp_q[byaw])
            q = grasp_q | {bx: grasp_q[bx] - PREGRASP * c, by: grasp_q[by] - PREGRASP * s}
        self.set_config(q, parts)
        gap, what = self.clearance()
        return (q, "") if gap > 0 else ({}, f"the approach hits the {what}")

    def _back_off(self, q: dict[str, float], parts) -> dict[str, float]:
        """Move a seed base back along its heading until it clears the furniture."""
        bx, by, byaw = self.spec.base_joints
        c, s = math.cos(q[byaw]), math.sin(q[byaw])
        for _ in range(8):
            self.set_config(q, parts)
            if self.clearance()[0] > 0.006:
                break
            q = q | {bx: q[bx] - 0.05 * c, by: q[by] - 0.05 * s}
        return q

    def _solve(self, T: np.ndarray, seed: dict[str, float] | None, parts) -> tuple[bool, str]:
        """Iterate the QP towards T; a seed frees and places the base, None keeps it where it is."""
        solver, task = self.solver, self.task
        task.T_world_frame = T
        if seed is not None:
            self.set_config(self._back_off(seed, parts), parts)
        for j in self.spec.base_joints:
            (solver.unmask_dof if seed is not None else solver.mask_dof)(j)
        p = T[:3, 3]
        for i in range(ITERATIONS + 1):
            if i:
                try:
                    solver.solve(True)
                except RuntimeError:
                    break  # an infeasible QP: the constraints cannot all hold from here
                self.robot.update_kinematics()
            if np.linalg.norm(self.robot.get_T_world_frame(self.spec.grasp_frame)[:3, 3] - p) < TOLERANCE:
                gap, what = self.clearance()
                return (True, "") if gap > 0 else (False, f"collision with the {what}")
        gap, what = self.clearance()
        if gap < 0.03:
            return False, f"blocked by the {what}"
        return False, f"out of reach ({p[2]:.2f} m high)"

    def waypoints_clear(self, waypoints: list[dict[str, float]], parts) -> tuple[bool, str]:
        for a, b in zip(waypoints, waypoints[1:], strict=False):
            ok, why = self.path_clear(a, b, parts)
            if not ok:
                return ok, why
        return True, ""

    def path_clear(self, start: dict[str, float], goal: dict[str, float], parts, steps: int = 8) -> tuple[bool, str]:
        """Check joint-space interpolation between two configurations for furniture collisions."""
        for k in range(1, steps + 1):
            t = k / steps
            self.set_config({j: (1 - t) * start[j] + t * goal[j] for j in goal}, parts)
            gap, what = self.clearance()
            if gap < 0:
                return False, f"the path hits the {what}"
        return True, ""


STAGE = 0.3  # m behind the pre-grasp base pose: where the arm unfolds, clear of the furniture


def approach_waypoints(spec: RobotSpec, reach: Reach) -> tuple[dict[str, float], list[dict[str, float]]]:
    """The staged approach the skills execute: (staging base pose, whole-body waypoints).

    Tucked at the staging pose, lift 10 cm above the pre-grasp height, arm out, base in, lower.
    """
    bx, by, byaw = spec.base_joints
    pre = reach.pregrasp
    stage = {bx: pre[bx] - STAGE * math.cos(pre[byaw]), by: pre[by] - STAGE * math.sin(pre[byaw]), byaw: pre[byaw]}
    tucked = dict(spec.postures["carry"]) | stage
    up = {"arm_lift_joint": min(0.69, pre["arm_lift_joint"] + 0.1)}
    arm = {j: pre[j] for j in spec.arm_joints}
    return stage, [tucked, tucked | up, arm | stage | up, pre | up, pre]


def _worst(reasons: list[str]) -> str:
    """The most telling reason across the approaches tried: a blocker beats plain distance."""
    for key in ("collision", "blocked", "the path hits", "the approach hits", "too high", "out of reach"):
        for r in reasons:
            if r.startswith(key):
                return r
    return reasons[0] if reasons else "no approach"
