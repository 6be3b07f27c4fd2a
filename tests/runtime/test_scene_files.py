"""One scene loader for both worlds: bad scenes are one-line errors, and fuzzed files never raise
anything else (the same for task files)."""

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inteliplan.evaluation.tasks import load_tasks
from inteliplan.runtime.errors import DataError
from inteliplan.runtime.scene_files import check_scene
from inteliplan.runtime.symbolic_robot import load_scene
from inteliplan.runtime.template import load_template
from tests.fuzz import mutate, mutations

HSR = load_template("hsr")
K = load_template("kitchen")
GOOD = {"robot": {"at": "home", "holding": None},
        "objects": [{"name": "orange", "at": "cupboard"}, {"name": "can", "at": "shelf", "unreachable": True}],
        "open": [], "faults": {"pick": "slip"}}
SCENE_KEYS = ("robot", "objects", "open", "faults", "at", "holding", "name", "hidden", 0, 1)


def write(tmp_path, raw, name="scene.json"):
    p = tmp_path / name
    p.write_text(raw if isinstance(raw, str) else json.dumps(raw, indent=1))
    return p


def test_a_good_scene_loads(tmp_path):
    robot = load_scene(write(tmp_path, GOOD), HSR)
    assert robot.world.objects == {"orange": "cupboard", "can": "shelf"} and robot.faults == {"pick": "slip"}


@pytest.mark.parametrize("raw,pattern", [
    ([1, 2], r"a JSON object \(a scene\), not list"),
    ({**GOOD, "objects": ["orange"]}, r"objects\[0\] to be an object, not str"),
    ({**GOOD, "objects": "orange"}, r"objects to be a list"),
    ({**GOOD, "robot": "home"}, r"robot to be an object, not str"),
    ({**GOOD, "robot": {"at": "home", "holdng": "can"}},
     r"robot.holdng to be one of the keys .*did you mean 'holding'"),
    ({**GOOD, "objects": [{"name": "orange", "at": "cupboard", "hiden": True}]}, r"did you mean 'hidden'"),
    ({**GOOD, "objects": [{"name": "orange", "at": "shelf"}, {"name": "orange", "at": "sofa"}]},
     r"objects\[1\].name used once"),
    ({**GOOD, "open": ["fridge"]}, r"open\[0\] to be a hsr container, not 'fridge'"),
    ({**GOOD, "faults": {"fly": "no wings"}}, r"faults keys to be skills"),
    ({**GOOD, "robot": {"at": "home", "holding": "unicorn"}}, r"robot.holding to be null or a hsr object"),
    ({**GOOD, "colour": "red"}, r"colour to be one of the keys"),
    # A list where a name goes (found by the fuzz test: a dict lookup raised TypeError).
    ({**GOOD, "robot": {"at": ["home"]}}, r"robot.at to be a hsr location, not \['home'\]"),
    ({**GOOD, "objects": [{"name": "orange", "at": ["shelf"]}]}, r"objects\[0\].at to be a hsr location"),
])
def test_bad_scenes_are_one_line_errors_in_both_worlds(tmp_path, raw, pattern):
    path = write(tmp_path, raw)
    with pytest.raises(DataError, match=pattern) as e:
        load_scene(path, HSR)
    assert "\n" not in str(e.value) and str(path) in str(e.value)
    with pytest.raises(DataError, match=pattern):  # what MuJoCo's loader runs first
        check_scene(raw, HSR, str(path))


def test_a_missing_or_broken_scene_file(tmp_path):
    with pytest.raises(DataError, match="a readable scene file"):
        load_scene(tmp_path / "nope.json", HSR)
    with pytest.raises(DataError, match=r":1: expected valid JSON"):
        load_scene(write(tmp_path, '{"robot": '), HSR)
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DataError, match="UTF-8"):
        load_scene(tmp_path / "bin.json", HSR)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations(SCENE_KEYS))
def test_fuzzed_scenes_load_or_give_the_typed_error(tmp_path, mutation):
    path = write(tmp_path, mutate(GOOD, *mutation))
    try:
        load_scene(path, HSR)
    except DataError as e:
        assert "\n" not in str(e)


TASK = {"id": "t", "family": "f", "instruction": "bring me the coke",
        "start": {"robot": {"at": "home", "holding": None}, "objects": [{"name": "coke", "at": "far_counter"},
                                                                        {"name": "pepsi", "at": "table"}]},
        "goal": {"any_of": [{"at": [["coke", "user"]]}, {"visits": ["table"]}]}, "guidance": ["any"]}


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations(SCENE_KEYS), st.sampled_from(["start", "goal", "any_of", "guidance", "visits", "id", "instruction"]))
def test_fuzzed_task_files_load_or_give_the_typed_error(tmp_path, mutation, head):
    op, path, value, cut, noise = mutation
    text = mutate(TASK, op, [head, *path], value, cut, noise)
    p = tmp_path / "tasks.jsonl"
    p.write_text(text.replace("\n", " ") + "\n", encoding="utf-8", errors="surrogateescape")
    try:
        load_tasks(p, K)
    except DataError as e:
        assert "\n" not in str(e)


@pytest.mark.parametrize("argv", [
    ["plan", "bring me the orange", "--world", "symbolic", "--scene", "{bad}"],
    ["plan", "bring me the orange", "--world", "symbolic", "--scene", "{missing}"],
    ["plan", "bring me the orange", "--world", "mujoco", "--scene", "{bad}"],
    ["eval", "--tasks", "{missing}", "--template", "kitchen", "--out", "{out}"],
    ["eval", "--tasks", "{badtask}", "--template", "kitchen", "--out", "{out}"],
])
def test_bad_paths_exit_2_with_one_line(tmp_path, capsys, argv):
    from inteliplan.cli import main

    files = {"bad": write(tmp_path, {**GOOD, "open": ["fridge"]}), "missing": tmp_path / "missing.json",
             "badtask": write(tmp_path, '{"id": "t", "instruction": "x", "start": [], "goal": {}}\n', "t.jsonl"),
             "out": tmp_path / "out"}
    assert main([a.format(**files) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "expected" in err[0] and "Traceback" not in err[0]
