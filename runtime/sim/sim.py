"""One running MuJoCo scene: model, data, the head camera, and small helpers on top of them."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from inteliplan.runtime.errors import InteLiPlanError
from inteliplan.runtime.sim.build import Placement, RobotSpec, build_model
from inteliplan.runtime.sim.layout import Layout


class RenderError(InteLiPlanError):
    pass


@dataclass
class Sim:
    layout: Layout
    robot: RobotSpec
    placements: list[Placement]
    fast_render: bool = True
    model: mujoco.MjModel = field(init=False)
    data: mujoco.MjData = field(init=False)

    def __post_init__(self):
        self.model = build_model(self.layout, self.robot, self.placements, self.fast_render)
        self.data = mujoco.MjData(self.model)
        self.objects = {p.name: p for p in self.placements}
        self._renderer: mujoco.Renderer | None = None
        self._head_camera = None
        self.frames: list[np.ndarray] = []  # filled when recording
        self.record_every = 0
        self.taps: list[tuple[int, Callable[[Sim], None]]] = []  # (every n steps, call): the LeRobot recorder
        self.viewer = None
        self._steps = 0
        self.hold_posture()

    # --- names and state -------------------------------------------------------------------
    def jid(self, joint: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, joint)

    def qpos(self, joint: str) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.jid(joint)]])

    def set_qpos(self, joint: str, value: float) -> None:
        self.data.qpos[self.model.jnt_qposadr[self.jid(joint)]] = value

    def actuator(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    def set_target(self, targets: dict[str, float]) -> None:
        for name, value in targets.items():
            self.data.ctrl[self.actuator(name)] = value

    def target(self, name: str) -> float:
        return float(self.data.ctrl[self.actuator(name)])

    def base_pose(self) -> tuple[float, float, float]:
        return tuple(self.qpos(j) for j in self.robot.base_joints)

    def body_pos(self, name: str) -> np.ndarray:
        return self.data.body(name).xpos.copy()

    def frame_pose(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        b = self.data.body(body)
        return b.xpos.copy(), b.xmat.reshape(3, 3).copy()

    def hold_posture(self) -> None:
        """Targets equal to the current joint positions: the robot holds still."""
        for i in range(self.model.nu):
            j = self.model.actuator_trnid[i, 0]
            self.data.ctrl[i] = self.data.qpos[self.model.jnt_qposadr[j]]
        mujoco.mj_forward(self.model, self.data)

    def place_robot(self, pose: tuple[float, float, float], joints: dict[str, float] | None = None) -> None:
        for j, v in zip(self.robot.base_joints, pose, strict=True):
            self.set_qpos(j, v)
        for j, v in (joints or {}).items():
            self.set_qpos(j, v)
        for j, (src, k) in self.robot.mimic.items():
            self.set_qpos(j, k * self.qpos(src))
        self.hold_posture()

    # --- time ------------------------------------------------------------------------------
    def step(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / self.model.opt.timestep))):
            mujoco.mj_step(self.model, self.data)
            self._steps += 1
            if self.record_every and self._steps % self.record_every == 0:
                self.frames.append(self.render_overview())
            for every, call in self.taps:
                if self._steps % every == 0:
                    call(self)
            if self.viewer is not None and self._steps % 20 == 0:
                self.viewer.sync()

    @property
    def time(self) -> float:
        return float(self.data.time)

    # --- cameras ---------------------------------------------------------------------------
    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            cam = self.robot.camera
            try:
                self._renderer = mujoco.Renderer(self.model, cam["height"], cam["width"])
            except Exception as e:  # mujoco.FatalError: no OpenGL context
                raise RenderError(_no_gl(e)) from None
        return self._renderer

    @property
    def head_camera(self):
        if self._head_camera is None:
            from inteliplan.runtime.sim.camera import HeadCamera

            cam = self.robot.camera
            try:
                self._head_camera = HeadCamera(self.model, "head_rgbd", cam["width"], cam["height"])
            except Exception as e:  # mujoco.FatalError or a GL error: no OpenGL context
                raise RenderError(_no_gl(e)) from None
        return self._head_camera

    def render_overview(self) -> np.ndarray:
        cam = mujoco.MjvCamera()
        x, y, _ = self.base_pose()
        cam.lookat[:] = [x, y, 0.6]
        cam.distance, cam.elevation, cam.azimuth = 3.5, -35.0, 210.0
        self.renderer.update_scene(self.data, cam)
        return self.renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._head_camera is not None:
            self._head_camera.close()
            self._head_camera = None


def _no_gl(e: Exception) -> str:
    return (f"MuJoCo could not render ({e}). Headless rendering needs MUJOCO_GL=egl (set now: "
            f"{os.environ.get('MUJOCO_GL')!r}) and the system packages libegl1 libegl-mesa0 "
            "libgl1-mesa-dri (scripts/setup.sh installs them)")


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
