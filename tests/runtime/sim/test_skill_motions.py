"""Skills run in physics and are verified in the simulated world."""

import math

import pytest

from inteliplan.runtime import contract as C
from tests.runtime.sim.conftest import HSR, KITCHEN, hsr_robot


def act(robot, text: str):
    skill, _, rest = text.partition("(")
    return robot.execute(C.Action(skill, tuple(a.strip() for a in rest.rstrip(")").split(","))))


def run(robot, *steps):
    for s in steps:
        r = act(robot, s)
        assert r.ok, (s, r.reason)


def test_pick_and_place_moves_the_object_to_the_target_in_physics(scene_file):
    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}])
    start = r.sim.time
    run(r, "go(dining_table)", "pick(apple)")
    assert r.holding == "apple" and r.robot_state() == C.RobotState("dining_table", "apple")
    run(r, "go(kitchen_counter)", "place(apple, kitchen_counter)")
    p = r.sim.body_pos("apple")
    assert r.locate(p) == "kitchen_counter" and p[2] == pytest.approx(0.9 + 0.04, abs=0.02)
    assert r.holding is None and r.sim.time - start > 20  # simulated seconds of motion, not a teleport


def test_open_and_close_move_the_container_joints(scene_file):
    r = hsr_robot(scene_file, [], start={"at": "cupboard"})
    run(r, "open(cupboard)")
    assert r.sim.qpos("cupboard_door") > 1.2
    run(r, "close(cupboard)")
    assert r.sim.qpos("cupboard_door") < 0.2
    run(r, "go(drawer)", "open(drawer)")
    assert r.sim.qpos("drawer_box") > 0.28
    run(r, "close(drawer)")
    assert r.sim.qpos("drawer_box") < 0.07


def test_put_in_drawer_then_take_out(scene_file):
    r = hsr_robot(scene_file, [{"name": "can", "at": "kitchen_counter"}])
    run(r, "go(drawer)", "open(drawer)", "go(kitchen_counter)", "pick(can)", "go(drawer)", "place(can, drawer)",
        "close(drawer)")
    assert r.locate(r.sim.body_pos("can")) == "drawer" and "can" not in r.look()  # out of sight when closed
    run(r, "open(drawer)", "pick(can)")
    assert r.holding == "can"


@pytest.mark.parametrize("fault,reason", [("slip", "slipped"), ("not grasped", "not grasped")])
def test_an_injected_grasp_fault_is_reported_and_the_object_stays_put(scene_file, fault, reason):
    r = hsr_robot(scene_file, [{"name": "mug", "at": "dining_table"}], faults={"pick": fault})
    run(r, "go(dining_table)")
    result = act(r, "pick(mug)")
    assert not result.ok and reason in result.reason and r.holding is None
    assert r.locate(r.sim.body_pos("mug")) == "dining_table"
    run(r, "pick(mug)")  # the fault fires once; the retry works


def test_a_jammed_door_is_reported_blocked(scene_file):
    r = hsr_robot(scene_file, [], start={"at": "cupboard"}, faults={"open": "blocked"})
    result = act(r, "open(cupboard)")
    assert not result.ok and "blocked" in result.reason and r.sim.qpos("cupboard_door") < 0.3


def test_unreachable_pick_fails_with_a_reason(scene_file):
    r = hsr_robot(scene_file, [{"name": "can", "at": "shelf", "unreachable": True}])
    run(r, "go(shelf)")
    result = act(r, "pick(can)")
    assert not result.ok and "cannot reach" in result.reason


def test_search_finds_what_is_behind_the_robot_and_turn_rotates_the_base(scene_file):
    from inteliplan.runtime.sim.skill_motions import WIDE_SCAN

    r = hsr_robot(scene_file, [{"name": "bottle", "at": "shelf"}], start={"at": "kitchen_counter"})
    assert "bottle" not in r.look(WIDE_SCAN)  # the shelf is behind the robot
    run(r, "search(bottle)")
    assert "bottle" in r.look(WIDE_SCAN)  # it stands where it saw it
    run(r, "pick(bottle)")
    assert r.holding == "bottle"
    yaw = r.sim.base_pose()[2]
    run(r, "turn(left)")
    assert math.remainder(r.sim.base_pose()[2] - yaw - math.pi / 2, 2 * math.pi) == pytest.approx(0, abs=0.05)


def test_search_reports_not_found_for_a_closed_container(scene_file):
    r = hsr_robot(scene_file, [{"name": "orange", "at": "cupboard"}])
    result = act(r, "search(orange)")
    assert not result.ok and "not found" in result.reason


def test_an_object_that_is_not_in_the_scene_is_refused(scene_file):
    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}])
    result = act(r, "pick(apple_7)")
    assert not result.ok and result.kind == "precondition" and "no apple_7" in result.reason


def test_the_planners_instance_names_map_back_to_the_scene(scene_file):
    r = hsr_robot(scene_file, [{"name": "apple_1", "at": "dining_table"}, {"name": "apple_2", "at": "kitchen_counter"}])
    r.observe((("apple", False),))
    run(r, "go(kitchen_counter)", "pick(apple_1)")  # apple_1 is the left one: the scene's apple_2
    assert r.holding == "apple_2" and r.robot_state().holding == "apple_1"  # names hold until the next look


def test_search_walks_the_room_when_the_local_look_fails(scene_file):
    """Behind a screen on the dining table, out of sight from the dock: the search goes to the
    surfaces in turn, stops where it sees the apple, and the pick works."""
    r = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table", "hidden": True}])
    result = act(r, "search(apple)")
    assert result.ok and result.info["places"] >= 1 and 0 < result.info["sim_s"] <= 60
    assert result.reason.startswith("seen from the ") and result.reason != "seen from the home"
    assert r.at == "dining_table"  # a search leaves the robot at what it found, as in the symbolic world
    assert act(r, "pick(apple)").ok and r.holding == "apple"


@pytest.mark.parametrize("objects,seed", [
    # The grasp pose cleared the screen, but the arm unfolding on the way in hit it.
    ([{"name": "apple", "at": "kitchen_counter"}, {"name": "can", "at": "living_table"},
      {"name": "banana", "at": "living_table", "hidden": True}], 54),
    # Seen from where the search stood, 8 mm off in height: no approach within 26 degrees of
    # straight on cleared the screen; one at 52 degrees does.
    ([{"name": "bottle", "at": "kitchen_counter"}, {"name": "orange", "at": "kitchen_counter"},
      {"name": "glass", "at": "living_table", "hidden": True}], 68),
])
def test_a_pick_behind_a_screen_finds_an_approach_that_clears_it(scene_file, objects, seed):
    """Two scenes of `bench/plan.py` whose fetch failed: the reach query accepts only an approach
    whose whole driven path is clear, and tries base placements wide enough to find one."""
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene

    r = load_mujoco_scene(scene_file({"robot": {"at": "home", "holding": None}, "objects": objects}), HSR, seed)
    target = objects[-1]["name"]
    run(r, "go(living_table)", f"search({target})", f"pick({target})")
    assert r.holding == target


@pytest.mark.parametrize("objects,seed", [
    ([{"name": "lime", "at": "shelf"}, {"name": "mug", "at": "dining_table"},
      {"name": "lemon", "at": "living_table", "hidden": True}], 17),
    ([{"name": "cup", "at": "shelf"}, {"name": "apple", "at": "kitchen_counter"},
      {"name": "orange", "at": "living_table", "hidden": True}], 9),
])
def test_the_search_looks_from_a_new_side_and_the_pick_goes_from_there(scene_file, objects, seed):
    """Two scenes of `bench/plan.py` whose search failed: the screen hides the object from the
    table's front as well as from the dock. The walk looks at the table from an end, the side
    least like those it was seen from, inside 60 s; the second scene's pick is blocked from every
    approach about the front and goes from the side the robot stands at."""
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene

    r = load_mujoco_scene(scene_file({"robot": {"at": "home", "holding": None}, "objects": objects}), HSR, seed)
    target = objects[-1]["name"]
    result = act(r, f"search({target})")
    assert result.ok and result.info["sim_s"] <= 60, (result.reason, result.info)
    front = r.layout.furniture["living_table"].stand_pose()
    assert math.dist(r.sim.base_pose()[:2], front[:2]) > 0.5  # not the front: that view is blocked
    run(r, f"pick({target})")
    assert r.holding == target


def kitchen_robot(scene_file, objects, seed=0):
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene

    return load_mujoco_scene(scene_file({"robot": {"at": "home", "holding": None}, "objects": objects}), KITCHEN, seed)


def test_a_second_object_goes_into_the_bowl_beside_the_first(scene_file):
    r = kitchen_robot(scene_file, [{"name": "orange", "at": "bowl"}, {"name": "granola_bar", "at": "table"}])
    run(r, "go(table)", "pick(granola_bar)", "go(bowl)", "place(granola_bar, bowl)")
    assert r.locate(r.sim.body_pos("granola_bar")) == "bowl" and r.locate(r.sim.body_pos("orange")) == "bowl"


def test_a_bottle_taller_than_the_drawer_is_refused_with_the_reason(scene_file):
    r = hsr_robot(scene_file, [{"name": "wine_bottle", "at": "dining_table"}])
    run(r, "go(drawer)", "open(drawer)", "go(dining_table)", "pick(wine_bottle)", "go(drawer)")
    result = act(r, "place(wine_bottle, drawer)")
    assert not result.ok and result.reason == "the wine_bottle does not fit in the drawer"
    assert r.holding == "wine_bottle"


def test_a_bag_of_chips_goes_into_the_drawer_and_comes_out(scene_file):
    r = kitchen_robot(scene_file, [{"name": "pretzels", "at": "table"}])
    run(r, "go(drawer)", "open(drawer)", "go(table)", "pick(pretzels)", "go(drawer)", "place(pretzels, drawer)",
        "close(drawer)")
    assert r.locate(r.sim.body_pos("pretzels")) == "drawer" and "pretzels" not in r.look()
    run(r, "open(drawer)", "pick(pretzels)")
    assert r.holding == "pretzels"


def test_a_place_where_nothing_stands_is_refused_with_the_reason(scene_file):
    r = kitchen_robot(scene_file, [{"name": "apple", "at": "table"}])
    run(r, "go(table)", "pick(apple)", "go(home)")
    result = act(r, "place(apple, home)")
    assert not result.ok and r.holding == "apple"
    assert result.reason == "there is no surface to put the apple on at the home"


def test_a_tall_can_grasped_level_is_set_down_upright(scene_file):
    """Released 1.5 cm up, the tea (20 cm tall) needed a lift past the level posture's limit:
    the hand tilted 30 degrees and the can fell over on the counter, or out of the bowl."""
    r = kitchen_robot(scene_file, [{"name": "tea", "at": "far_counter"}, {"name": "orange", "at": "bowl"}])
    run(r, "go(far_counter)", "pick(tea)", "go(bowl)", "place(tea, bowl)")
    up = r.sim.data.xmat[r.sim.model.body("tea").id].reshape(3, 3)[2, 2]
    assert r.locate(r.sim.body_pos("tea")) == "bowl" and up > 0.95


def test_a_strict_robot_picks_only_where_the_object_stands_and_places_only_at_the_target(scene_file):
    """As the symbolic world scores a plan: a pick away from its object and a place away from its
    target are refused (preconditions); the robot that is not strict walks there by itself."""
    objects = [{"name": "apple", "at": "dining_table"}]
    r = hsr_robot(scene_file, objects)
    refused = act(r, "pick(apple)")
    assert not refused.ok and refused.kind == "precondition" and "not at the dining_table" in refused.reason
    run(r, "go(dining_table)", "pick(apple)")
    refused = act(r, "place(apple, kitchen_counter)")
    assert not refused.ok and refused.kind == "precondition" and r.holding == "apple"
    walker = hsr_robot(scene_file, objects)
    walker.strict = False
    assert act(walker, "pick(apple)").ok and walker.holding == "apple"


def test_two_things_fit_on_the_persons_tray_and_a_bin_takes_one_on_another(scene_file):
    """The tray held the coke in its middle and had no room left for a bag of chips; a bin's
    floor, with the sponge on it, had none for the paper towel, which drops onto it instead."""
    objects = [("coke", "table"), ("rice_chips", "table"), ("sponge", "far_counter"), ("paper_towel", "far_counter")]
    r = kitchen_robot(scene_file, [{"name": n, "at": at} for n, at in objects])
    run(r, "go(table)", "pick(coke)", "go(user)", "place(coke, user)",
        "go(table)", "pick(rice_chips)", "go(user)", "place(rice_chips, user)")
    assert {r.where("coke"), r.where("rice_chips")} == {"user"}
    run(r, "go(far_counter)", "pick(sponge)", "go(trash)", "place(sponge, trash)",
        "go(far_counter)", "pick(paper_towel)", "go(trash)", "place(paper_towel, trash)")
    assert {r.where("sponge"), r.where("paper_towel")} == {"trash"}
