"""Motion on the simulated robot: position-controlled joint trajectories, base paths, the grasp.

Trajectories are linear interpolations of actuator targets at the robot's velocity limits,
tracked by MuJoCo position actuators while the physics steps; nothing is teleported.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from inteliplan.runtime.sim.layout import Furniture, Layout
from inteliplan.runtime.sim.sim import Sim, wrap

VMAX = {"base_x_joint": 0.22, "base_y_joint": 0.22, "base_yaw_joint": 1.0, "arm_lift_joint": 0.2,
        "arm_flex_joint": 1.2, "arm_roll_joint": 2.0, "wrist_flex_joint": 1.5, "wrist_roll_joint": 1.5,
        "head_pan_joint": 1.0, "head_tilt_joint": 1.0, "hand_l_finger_joint": 0.1}
CONTROL_DT = 0.02  # s between target updates
SETTLE = 0.3  # s to let the tracking error die out after a trajectory


def drive(sim: Sim, goal: dict[str, float], speed: float = 1.0, settle: float = SETTLE) -> float:
    """Move actuator targets linearly to `goal` at the joints' velocity limits; returns the error."""
    start = {j: sim.target(j) for j in goal}
    if "base_yaw_joint" in goal:  # turn the short way round
        yaw = start["base_yaw_joint"]
        goal = goal | {"base_yaw_joint": yaw + wrap(goal["base_yaw_joint"] - yaw)}
    duration = max([abs(goal[j] - start[j]) / (VMAX.get(j, 1.0) * speed) for j in goal] + [CONTROL_DT])
    steps = max(1, math.ceil(duration / CONTROL_DT))
    for k in range(1, steps + 1):
        t = k / steps
        sim.set_target({j: (1 - t) * start[j] + t * goal[j] for j in goal})
        sim.step(CONTROL_DT)
    sim.step(settle)
    return max(abs(sim.qpos(j) - goal[j]) for j in goal)


# --- base paths --------------------------------------------------------------------------------
def footprints(layout: Layout) -> list[tuple[Furniture, tuple[float, float, float, float]]]:
    """Each colliding piece's floor rectangle in its own frame: (piece, (x0, x1, y0, y1))."""
    out = []
    for piece in layout.furniture.values():
        boxes = [b for b in piece.boxes if b.collide and b.pos[2] - b.half[2] < 1.0]
        if not boxes:
            continue
        x0 = min(b.pos[0] - b.half[0] for b in boxes)
        swing = max([p.range[1] if p.joint == "slide" else piece.width for p in piece.parts] + [0.0])
        x1 = max(b.pos[0] + b.half[0] for b in boxes) + swing  # room for the door or drawer to open
        y0 = min(b.pos[1] - b.half[1] for b in boxes)
        y1 = max(b.pos[1] + b.half[1] for b in boxes)
        out.append((piece, (x0, x1, y0, y1)))
    return out


def point_clear(layout: Layout, p, radius: float, ignore: str | None = None) -> str | None:
    """The furniture a disc of `radius` at p would hit, or None."""
    for piece, (x0, x1, y0, y1) in footprints(layout):
        if piece.name == ignore:
            continue
        lx, ly, _ = piece.to_local((p[0], p[1], 0.0))
        dx, dy = max(x0 - lx, 0.0, lx - x1), max(y0 - ly, 0.0, ly - y1)
        if math.hypot(dx, dy) < radius:
            return piece.name
    return None


def segment_clear(layout: Layout, a, b, radius: float, ignore: tuple[str, ...] = ()) -> str | None:
    n = max(2, math.ceil(math.dist(a[:2], b[:2]) / 0.05))
    for k in range(n + 1):
        t = k / n
        p = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        hit = point_clear(layout, p, radius)
        if hit and hit not in ignore:
            return hit
    return None


def base_route(layout: Layout, start, goal, radius: float, ends: tuple[str, ...]) -> list | None:
    """A straight line, or two through the room's hub; None when both are blocked.

    The pieces at either end are ignored near the ends: the robot stands close to them.
    """
    for route in ([goal], [(*layout.hub, goal[2]), goal]):
        points = [start, *route]
        if all(segment_clear(layout, a, b, radius, ends) is None for a, b in zip(points, points[1:], strict=False)):
            return route
    return None


# --- the gripper and the grasp -----------------------------------------------------------------
def set_gripper(sim: Sim, opening: float) -> None:
    drive(sim, {sim.robot.gripper["joint"]: opening})


def weld_id(sim: Sim, obj: str) -> int:
    return mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_EQUALITY, f"grasp/{obj}")


def attach(sim: Sim, obj: str) -> None:
    """Weld the object to the palm where it is now, so that it does not jump."""
    hand_p, hand_R = sim.frame_pose(sim.robot.hand_body)
    obj_p, obj_R = sim.frame_pose(obj)
    rel_p = hand_R.T @ (obj_p - hand_p)
    rel_q = np.zeros(4)
    mujoco.mju_mat2Quat(rel_q, (hand_R.T @ obj_R).flatten())
    e = weld_id(sim, obj)
    sim.model.eq_data[e, 0:3] = 0.0  # anchor on the object body origin
    sim.model.eq_data[e, 3:6] = rel_p
    sim.model.eq_data[e, 6:10] = rel_q
    sim.model.eq_data[e, 10] = 1.0
    sim.data.eq_active[e] = 1


def detach(sim: Sim, obj: str) -> None:
    sim.data.eq_active[weld_id(sim, obj)] = 0


def in_grasp(sim: Sim, obj: str, half_gap: float) -> bool:
    """Is the object between the open fingers: its centre within the gap across them, and close
    enough along the fingers' width and length for the 3 cm wide, 8 cm long fingers to hold it?"""
    gp, gR = sim.frame_pose(sim.robot.grasp_frame)
    local = gR.T @ (sim.body_pos(obj) - gp)
    extent = max(sim.objects[obj].size)  # the largest half-size: a lying can is long
    return abs(local[0]) < 0.02 + extent and abs(local[1]) < half_gap and abs(local[2]) < 0.04 + extent
