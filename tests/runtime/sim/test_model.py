"""The HSR model against the kinematic facts (../shared/reference/hsr.md) and the compiled scenes."""

import math
from pathlib import Path

import mujoco
import numpy as np
import placo
import pytest

from inteliplan.runtime.sim.build import build_model, load_robot_spec
from inteliplan.runtime.sim.layout import load_layout
from inteliplan.runtime.template import templates_root

URDF = templates_root() / "hsr" / "hsr.urdf"

# (joints, frame, position in the base frame) from the facts table.
FACTS = [
    ({}, "hand_palm_link", (0.158, 0.078, 0.826)),
    ({"arm_lift_joint": 0.69}, "hand_palm_link", (0.158, 0.078, 1.516)),
    ({"arm_flex_joint": -math.pi / 2}, "hand_palm_link", (0.627, 0.078, 0.323)),
    ({"arm_flex_joint": -math.pi / 2, "arm_lift_joint": 0.69}, "hand_palm_link", (0.627, 0.078, 1.013)),
    ({"wrist_flex_joint": -math.pi / 2}, "hand_palm_link", (0.287, 0.078, 0.673)),
    ({"arm_flex_joint": -2.62, "wrist_flex_joint": -1.92}, "hand_palm_link", (None, None, 0.026)),
    ({}, "head_rgbd_sensor_link", (-0.060, 0.022, 0.967)),
    ({"arm_lift_joint": 0.69}, "head_rgbd_sensor_link", (None, None, 1.312)),
]


@pytest.mark.parametrize("joints,frame,expected", FACTS)
def test_placo_fk_matches_the_facts_table(joints, frame, expected):
    robot = placo.RobotWrapper(str(URDF), placo.Flags.ignore_collisions)
    for j, v in joints.items():
        robot.set_joint(j, v)
    robot.set_joint("torso_lift_joint", 0.5 * joints.get("arm_lift_joint", 0.0))  # the mimic
    robot.update_kinematics()
    got = robot.get_T_world_frame(frame)[:3, 3]
    for g, e in zip(got, expected, strict=True):
        if e is not None:
            assert g == pytest.approx(e, abs=1.5e-3)


def test_mujoco_compiles_the_same_kinematics_with_the_torso_mimic():
    m = mujoco.MjModel.from_xml_path(str(URDF))
    d = mujoco.MjData(m)
    d.qpos[m.jnt_qposadr[m.joint("arm_lift_joint").id]] = 0.69
    d.qpos[m.jnt_qposadr[m.joint("arm_flex_joint").id]] = -math.pi / 2
    mujoco.mj_forward(m, d)
    assert d.body("hand_palm_link").xpos == pytest.approx((0.6265, 0.078, 1.013), abs=1.5e-3)
    assert any(m.eq_type[i] == mujoco.mjtEq.mjEQ_JOINT for i in range(m.neq))  # torso follows the lift


def test_camera_optical_frame_looks_forward():
    spec = load_robot_spec(templates_root() / "hsr" / "robot.json")
    layout = load_layout(templates_root() / "hsr", ())
    m = build_model(layout, spec, [])
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = m.camera("head_rgbd").id
    # A MuJoCo camera looks along its -z: that must be the robot's +x at zero head angles.
    assert (d.cam_xmat[cam].reshape(3, 3) @ np.array([0, 0, -1.0])) == pytest.approx((1, 0, 0), abs=1e-6)
    assert m.cam_fovy[cam] == pytest.approx(46.4, abs=0.1)


@pytest.mark.parametrize("name", ["hsr", "kitchen"])
def test_templates_compile_and_step_without_warnings(name, scene_file):
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene
    from inteliplan.runtime.template import load_template

    template = load_template(name)
    robot = load_mujoco_scene(Path(templates_root() / name / "scenes" / "default.json"), template)
    robot.sim.step(2.0)
    assert all(int(w.number) == 0 for w in robot.sim.data.warning), [
        (mujoco.mjtWarning(i).name, int(w.number)) for i, w in enumerate(robot.sim.data.warning) if w.number
    ]
    # Objects rest on their supports: nothing fell to the floor.
    for obj in robot.sim.objects:
        assert robot.locate(robot.sim.body_pos(obj)) is not None, obj
