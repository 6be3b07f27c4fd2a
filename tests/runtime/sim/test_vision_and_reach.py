"""Vision sees what the camera sees; placo says what the arm can reach."""

import math
import time

import pytest

from inteliplan.runtime.sim.vision import Detection, Frame
from tests.runtime.sim.conftest import HSR, KITCHEN, hsr_robot


def test_vision_finds_visible_objects_and_misses_hidden_ones(scene_file):
    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}, {"name": "orange", "at": "cupboard"},
                               {"name": "banana", "at": "dining_table", "hidden": True}])
    seen = r.look()
    assert "apple" in seen and "orange" not in seen and "banana" not in seen
    d = seen["apple"]
    assert math.dist(d.position, r.sim.body_pos("apple")) < 0.03  # depth back-projection, in the map frame
    assert d.label == "apple" and d.pixels > 20 and 0 < d.visible_fraction <= 1
    assert d.side == "right"  # the dining table is to the right of the dock's heading
    x0, y0, x1, y1 = d.box
    assert 0 <= x0 < x1 <= 640 and 0 <= y0 < y1 <= 480


def test_opening_the_cupboard_reveals_what_is_inside(scene_file):
    r = hsr_robot(scene_file, [{"name": "orange", "at": "cupboard"}], start={"at": "cupboard"})
    assert "orange" not in r.look()
    r.sim.set_qpos("cupboard_door", 1.6)
    r.sim.hold_posture()
    assert "orange" in r.look()


def test_observe_reports_twins_left_and_right_of_the_robot(scene_file):
    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}, {"name": "apple_2", "at": "kitchen_counter"}])
    t0 = time.perf_counter()
    (sighting,), feasibility = r.observe((("apple", False),))
    wall = time.perf_counter() - t0
    # From the dock the kitchen counter is ahead-left and the dining table is to the right.
    # Perception names the instances left to right, as the training data does.
    assert [(i.name, i.side, i.location) for i in sighting.instances] == [
        ("apple_1", "left", "kitchen_counter"), ("apple_2", "right", "dining_table")]
    assert dict(feasibility) == {"apple_1": True, "apple_2": True}
    assert r.scene_name("apple_1") == "apple_2" and r.shown("apple") == "apple_2"
    vision_s, feasibility_s = r.last_timings["vision_s"], r.last_timings["feasibility_s"]
    assert vision_s > 0 and feasibility_s > 0 and vision_s + feasibility_s <= wall  # this call's, apart


def test_a_custom_detector_plugs_in(scene_file):
    class Nothing:
        def detect(self, frame: Frame) -> list[Detection]:
            assert frame.depth.shape == (480, 640)
            return []

    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}])
    r.detector = Nothing()
    assert r.look() == {}


@pytest.mark.parametrize("where,flags,ok,why", [
    ("dining_table", {}, True, ""),
    ("living_table", {}, True, ""),
    ("shelf", {}, True, ""),
    ("shelf", {"unreachable": True}, False, "shelf"),  # too deep, or placo finds the shelf in the way
    ("cupboard", {}, False, "inside the closed cupboard"),
])
def test_feasibility_on_tables_shelves_and_containers(scene_file, where, flags, ok, why):
    r = hsr_robot(scene_file, [{"name": "mug", "at": where, **flags}])
    from inteliplan.runtime.sim.vision import Detection as D

    p = tuple(r.sim.body_pos("mug"))
    reach = r.can_pick(D("mug", "mug", p, (0, 0, 1, 1), 1, 1.0))
    assert reach.ok is ok and why in reach.reason
    if ok:  # the solution is a whole-body configuration: base and arm joints
        assert {"base_x_joint", "arm_lift_joint", "wrist_flex_joint"} <= set(reach.grasp)


def test_nothing_above_reach_height(scene_file):
    r = hsr_robot(scene_file, [])
    reach = r.reach.query((1.0, -2.2, 1.7), -math.pi / 2, r.part_state())
    assert not reach.ok and "too high" in reach.reason


def test_sense_returns_joint_state_images_and_detections(scene_file):
    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}]).connect()
    r.sim.set_qpos("head_pan_joint", -0.5)
    r.sim.hold_posture()
    o = r.sense()
    assert o.rgb.shape == (480, 640, 3) and o.depth.shape == (480, 640)
    assert o.joints["head_pan_joint"] == pytest.approx(-0.5) and "arm_lift_joint" in o.joints
    assert [d.instance for d in o.detections] == ["apple"]


def test_reachability_leaves_no_files_behind(scene_file, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}])
    assert r.can_pick(r.look()["apple"]).ok
    assert list((tmp_path / "tmp").iterdir()) == []  # placo's URDF copies were removed once parsed


def test_the_pipelined_scan_sees_what_a_frame_by_frame_scan_sees(scene_file):
    """look() renders a view while the head moves on; the same scan reading each frame before
    the head moves must find the same objects, at the same pixels and positions."""
    objects = [{"name": "apple", "at": "dining_table"}, {"name": "mug", "at": "kitchen_counter"},
               {"name": "orange", "at": "living_table"}]
    piped = hsr_robot(scene_file, objects).look()
    plain = hsr_robot(scene_file, objects).look(pipelined=False)
    assert len(piped) >= 2 and piped == plain


def test_geom_ids_from_the_red_byte_match_the_whole_colour(scene_file):
    import mujoco
    import numpy as np

    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}])
    cam = r.sim.head_camera
    cam.start_segmentation(r.sim.data)
    _, ids = cam.read_segmentation()
    rgb = np.flipud(cam._rgb)
    cam._rgba[:, :, :3] = rgb
    words = cam._rgba.view(np.uint32)[:, :, 0]
    lookup = {g.segid + 1: g.objid for g in cam.scene.geoms[: cam.scene.ngeom]
              if g.segid != -1 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM}
    expected = np.vectorize(lambda w: lookup.get(int(w), -1))(words)
    assert cam.scene.ngeom < 256 and (ids >= 0).any() and np.array_equal(ids, expected)


def test_an_object_the_scene_does_not_hide_stands_in_sight(scene_file):
    """The scene builder keeps each object off the line of sight to the others: in this kitchen
    scene (the task file's) the apple once stood straight behind the 7up and vision missed it."""
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene
    from tests.runtime.sim.conftest import KITCHEN

    objects = [("coke", "far_counter"), ("apple", "table"), ("sponge", "close_counter"),
               ("rice_chips", "close_counter"), ("seven_up", "table"), ("energy_bar", "far_counter"),
               ("water_bottle", "bowl")]
    scene = {"robot": {"at": "home", "holding": None}, "objects": [{"name": n, "at": a} for n, a in objects]}
    seen = load_mujoco_scene(scene_file(scene), KITCHEN).look()
    assert {"apple", "seven_up", "coke", "sponge", "rice_chips"} <= set(seen)


ON_EVERY_SURFACE = {
    "hsr": [("apple", "living_table"), ("mug", "dining_table"), ("bottle", "kitchen_counter"), ("can", "shelf")],
    # The bowl too: with a 4.4 cm rim, a banana in it showed 21 pixels from the table and none
    # from the dock 5 m away; its 2 cm rim shows it from everywhere.
    "kitchen": [("coke", "close_counter"), ("apple", "far_counter"), ("sponge", "table"), ("banana", "bowl")],
}


@pytest.mark.parametrize("template_name", ["hsr", "kitchen"])
def test_the_first_look_sees_every_open_surface_from_every_start(scene_file, template_name):
    """Standing anywhere, at the person's spot facing them included, the round's first look
    reports what a person there would see by turning round; and the robot faces as before."""
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene

    t = HSR if template_name == "hsr" else KITCHEN
    objects = ON_EVERY_SURFACE[template_name]
    missed = {}
    for start in t.locations:
        scene = {"robot": {"at": start, "holding": None}, "objects": [{"name": o, "at": at} for o, at in objects]}
        r = load_mujoco_scene(scene_file(scene, f"{start}.json"), t)
        before = r.sim.base_pose()
        sightings, _ = r.observe(tuple((o, False) for o, _ in objects))
        got = {s.name: [i.location for i in s.instances] for s in sightings}
        missed.update({(start, o): got[o] for o, at in objects if got[o] != [at]})
        turned = r.sim.base_pose()[2] - before[2]
        assert abs(math.remainder(turned, 2 * math.pi)) < 0.05, start
        r.close()
    assert not missed
