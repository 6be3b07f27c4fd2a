"""Scene files and seeded scene generation."""

import json

import pytest

from inteliplan.runtime.errors import DataError
from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene
from inteliplan.runtime.sim.scene_setup import generate_scene
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import templates_root
from tests.runtime.sim.conftest import HSR, KITCHEN

HSR_DEFAULT = templates_root() / "hsr" / "scenes" / "default.json"


def test_a_misspelt_object_names_the_file_line_and_the_closest_name(tmp_path):
    path = tmp_path / "scene.json"
    lines = ["{", '  "robot": {"at": "home"},', '  "objects": [',
             '    {"name": "aple", "at": "dining_table"}', "  ]", "}"]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError) as e:
        load_mujoco_scene(path, HSR)
    assert e.value.line == 4 and "scene.json:4" in str(e.value) and "did you mean 'apple'" in str(e.value)


def test_an_unknown_location_is_reported(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps({"objects": [{"name": "apple", "at": "the_moon"}]}))
    with pytest.raises(DataError, match=r"objects\[0\].at to be a hsr location, not 'the_moon'"):
        load_mujoco_scene(path, HSR)


@pytest.mark.parametrize("template", [HSR, KITCHEN], ids=["hsr", "kitchen"])
def test_generated_scenes_are_seeded_and_load(tmp_path, template):
    a, b = generate_scene(template, 7), generate_scene(template, 7)
    assert a == b and a != generate_scene(template, 8)
    assert len(a["objects"]) >= 6 and any(not template.objects[base_name(o["name"])].seen for o in a["objects"])
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(a))
    robot = load_mujoco_scene(path, template, 7)
    for o in a["objects"]:
        assert robot.locate(robot.sim.body_pos(o["name"])) == o["at"], o


def test_generation_covers_hidden_unreachable_and_twins():
    scenes = [generate_scene(HSR, s) for s in range(20)]
    objs = [o for s in scenes for o in s["objects"]]
    assert any(o["at"] in HSR.containers for o in objs)
    assert any(o.get("unreachable") for o in objs)
    assert any(o["name"].endswith("_2") for o in objs)


def test_scene_command_writes_the_scene_a_render_and_the_mjcf(tmp_path):
    import mujoco

    from inteliplan.cli import main

    out, png, xml = tmp_path / "s.json", tmp_path / "s.png", tmp_path / "s.xml"
    assert main(["scene", "--seed", "3", "--out", str(out), "--png", str(png), "--mjcf", str(xml)]) == 0
    assert json.loads(out.read_text())["seed"] == 3 and png.stat().st_size > 10_000
    assert mujoco.MjModel.from_xml_path(str(xml)).nu == 13  # 11 robot actuators, the door, the drawer


def test_recording_writes_frames_and_a_video(tmp_path):
    from inteliplan.runtime import contract as C

    robot = load_mujoco_scene(HSR_DEFAULT, HSR)
    robot.start_recording(tmp_path / "rec", every_s=1.0)
    assert robot.execute(C.Action("go", ("dining_table",))).ok
    lines = robot.finish()
    frames = sorted((tmp_path / "rec").glob("frame_*.png"))
    assert len(frames) >= 5 and lines[0].startswith(f"recording: {len(frames)} frames")


def test_a_long_box_claims_the_room_it_takes_not_its_bounding_circle():
    from inteliplan.runtime.sim.build import Placement
    from inteliplan.runtime.sim.scene_setup import clearance, object_radius

    bar = Placement("granola_bar", "box", (0.06, 0.02, 0.01), (1, 1, 1, 1), (0.0, 0.0, 0.0))
    apple = Placement("apple", "sphere", (0.04,), (1, 1, 1, 1), (0.0, 0.08, 0.0))  # beside the bar's long side
    assert 0.08 - object_radius(bar) - 0.04 < 0 < clearance(bar, apple) == pytest.approx(clearance(apple, bar))
    end_on = Placement("apple", "sphere", (0.04,), (1, 1, 1, 1), (0.08, 0.0, 0.0))  # at its end: they overlap
    assert clearance(bar, end_on) < 0


def test_a_second_object_finds_room_in_the_bowl_within_reach():
    import random

    from inteliplan.runtime.sim.layout import load_layout
    from inteliplan.runtime.sim.scene_setup import _reachable, clearance, find_spot, free_spots

    layout = load_layout(KITCHEN.folder, tuple(KITCHEN.locations))
    bowl = layout.furniture["bowl"]
    rng = random.Random(0)
    orange = find_spot(KITCHEN, bowl, "orange", [], rng, back=False)
    assert orange is not None and _reachable(layout, bowl, orange, None)
    spots = free_spots(KITCHEN, bowl, "tea", [orange], rng, back=False, spread=True)
    assert len(spots) >= 2 and all(clearance(s, orange) > bowl.region.gap for s in spots)
    assert any(_reachable(layout, bowl, s, None) for s in spots[:4])
