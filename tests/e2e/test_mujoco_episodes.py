"""End-to-end episodes in MuJoCo: the real SmolLM2 with the shipped adapter plans, the simulated
HSR sees with its head camera, checks reach with placo and executes in physics. Each test
asserts where the object physically ends up."""

import json
import time

import pytest

from inteliplan.runtime.episode import run_episode
from inteliplan.runtime.persons import ScriptedPerson
from inteliplan.runtime.planner import Planner
from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene
from inteliplan.runtime.template import load_template
from tests.e2e.helpers import MovingPerson

HSR = load_template("hsr")


@pytest.fixture(scope="module")
def planner():
    return Planner.load(HSR)


@pytest.fixture
def robot(tmp_path):
    def make(objects, **extra):
        path = tmp_path / "scene.json"
        path.write_text(json.dumps({"robot": {"at": "home", "holding": None}, "objects": objects, **extra}))
        return load_mujoco_scene(path, HSR)

    return make


def where(r, obj):
    return r.locate(r.sim.body_pos(obj))


def episode(planner, r, request, replies):
    return run_episode(planner, r, request, ScriptedPerson(list(replies)), say=lambda s: None)


def test_fetch_without_failure(planner, robot):
    r = robot([{"name": "apple", "at": "dining_table"}, {"name": "mug", "at": "kitchen_counter"}])
    t0 = time.perf_counter()
    e = episode(planner, r, "bring me the apple", [])
    wall = time.perf_counter() - t0
    assert e.status == "success" and where(r, "apple") == "user"
    assert where(r, "mug") == "kitchen_counter"
    # The round's parts are timed apart, each within the episode's wall time, not summed twice.
    t = e.rounds[0].timings
    parts = [t["vision_s"], t["feasibility_s"], t["planner_s"], t["execution_s"]]
    assert all(x > 0 for x in parts) and sum(parts) <= wall


def test_vision_failure_then_cupboard_guidance(planner, robot):
    r = robot([{"name": "orange", "at": "cupboard"}, {"name": "apple", "at": "dining_table"}])
    e = episode(planner, r, "bring me an orange", ["it's in the cupboard"])
    assert e.rounds[0].reply_kind == "message"
    assert e.status == "success" and where(r, "orange") == "user"


def test_feasibility_failure_then_the_person_moves_it(planner, robot):
    r = robot([{"name": "can", "at": "shelf", "unreachable": True}, {"name": "apple", "at": "dining_table"}])
    person = MovingPerson(r, "can", "dining_table", ["I moved it to the dining table, try again"])
    e = run_episode(planner, r, "get me the can", person, say=lambda s: None)
    assert e.rounds[0].prompt_fields["feasibility"].startswith("can out of reach")  # seen, and placo says out of reach
    assert e.status == "success" and where(r, "can") == "user"


def test_injected_grasp_slip_is_recovered(planner, robot):
    r = robot([{"name": "lemon", "at": "kitchen_counter"}], faults={"pick": "slip"})
    e = episode(planner, r, "fetch the lemon for me", ["try again"])
    assert e.rounds[0].results[-1] == {"action": "pick(lemon)", "ok": False, "reason": "the grasp slipped"}
    assert e.status == "success" and where(r, "lemon") == "user"


def test_ambiguous_task_answered_with_a_choice(planner, robot):
    r = robot([{"name": "bottle", "at": "living_table"}, {"name": "can", "at": "kitchen_counter"},
               {"name": "mug", "at": "dining_table"}])
    e = episode(planner, r, "I want something to drink", ["the bottle please"])
    assert e.rounds[0].reply_kind == "message"
    assert e.status == "success" and where(r, "bottle") == "user" and where(r, "can") == "kitchen_counter"


def test_ambiguous_reference_resolved_by_side(planner, robot):
    # From the dock the kitchen counter is ahead-left and the dining table to the right.
    r = robot([{"name": "apple_1", "at": "dining_table"}, {"name": "apple_2", "at": "kitchen_counter"}])
    e = episode(planner, r, "bring me the apple", ["the one on the left"])
    assert e.rounds[0].reply_kind == "message"
    assert e.status == "success" and where(r, "apple_2") == "user" and where(r, "apple_1") == "dining_table"


def test_two_round_case(planner, robot):
    r = robot([{"name": "orange_1", "at": "dining_table"}, {"name": "orange_2", "at": "kitchen_counter"},
               {"name": "banana", "at": "living_table"}])
    e = episode(planner, r, "bring me some fruit", ["the orange please", "the one on the right"])
    assert [x.reply_kind for x in e.rounds[:2]] == ["message", "message"]
    assert e.status == "success" and where(r, "orange_1") == "user"


def test_a_users_own_template_folder_runs_in_mujoco(planner, tmp_path):
    """`--template PATH`: the world, the scenes and the robot come from that folder, not from the
    package's template of the same name."""
    import dataclasses
    import shutil

    from inteliplan.runtime.errors import TemplateError
    from inteliplan.runtime.template import templates_root

    mine = tmp_path / "my_flat"
    shutil.copytree(templates_root() / "hsr", mine)
    (mine / "scenes" / "default.json").write_text(json.dumps(
        {"robot": {"at": "home", "holding": None}, "objects": [{"name": "apple", "at": "dining_table"}]}))
    t = load_template(mine)
    assert t.name == "my_flat" and t.folder == mine
    r = load_mujoco_scene(mine / "scenes" / "default.json", t)
    assert r.layout.folder == mine and r.layout.robot_file.is_relative_to(mine)
    e = episode(dataclasses.replace(planner, template=t), r, "bring me the apple", [])
    assert e.status == "success" and where(r, "apple") == "user"
    (mine / "world.json").write_text("{")
    with pytest.raises(TemplateError, match="my_flat"):
        load_mujoco_scene(mine / "scenes" / "default.json", t)
