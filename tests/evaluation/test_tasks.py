import json

import pytest

from inteliplan.evaluation.tasks import load_tasks
from inteliplan.runtime.errors import DataError
from inteliplan.runtime.template import load_template

K = load_template("kitchen")
GOOD = {"id": "t1", "instruction": "bring me the coke",
        "start": {"robot": {"at": "home"}, "objects": [{"name": "coke", "at": "far_counter"}]},
        "goal": {"at": [["coke", "user"]]}}


def write(tmp_path, *rows):
    p = tmp_path / "tasks.jsonl"
    p.write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in rows))
    return p


def test_example_task_file_loads():
    from pathlib import Path
    tasks = load_tasks(Path(__file__).resolve().parents[2] / "examples" / "kitchen_tasks.jsonl", K)
    assert len(tasks) >= 20 and tasks[0].goals[0].holding == "coke"


@pytest.mark.parametrize("mutate,pattern", [
    (lambda t: t["start"]["objects"][0].__setitem__("name", "cokee"),
     r"tasks.jsonl:2: expected start.objects\[0\].name to be a kitchen object, not 'cokee'; did you mean 'coke'"),
    (lambda t: t["start"]["objects"][0].__setitem__("at", "far counter"),
     r":2: expected start.objects\[0\].at to be a kitchen location, not 'far counter'; did you mean 'far_counter'"),
    (lambda t: t["goal"].__setitem__("at", [["pepsi", "user"]]), r"goal.at\[0\]\[0\]: a start object"),
    (lambda t: t.__setitem__("goal", {}), r"goal: at least one of"),
    (lambda t: t.__setitem__("expect", "confusion"), r"expect: 'plan' or a failure category"),
    (lambda t: t.__setitem__("colour", "red"), r"colour: one of the keys"),
    (lambda t: t.pop("instruction"), r"instruction: a non-empty string"),
])
def test_errors_give_line_and_field(tmp_path, mutate, pattern):
    bad = json.loads(json.dumps(GOOD))
    bad["id"] = "t2"
    mutate(bad)
    with pytest.raises(DataError, match=pattern):
        load_tasks(write(tmp_path, GOOD, bad), K)


def test_broken_json_and_duplicate_ids(tmp_path):
    with pytest.raises(DataError, match=r":2: expected one JSON object per line"):
        load_tasks(write(tmp_path, GOOD, "{oops"), K)
    with pytest.raises(DataError, match=r":2: expected id: a unique id"):
        load_tasks(write(tmp_path, GOOD, GOOD), K)


def _one(tmp_path, **changes):
    task = json.loads(json.dumps(GOOD)) | changes
    return load_tasks(write(tmp_path, task), K)[0]


TWO_SODAS = {"robot": {"at": "home"}, "objects": [{"name": "coke", "at": "far_counter"},
                                                   {"name": "pepsi", "at": "table"}]}


def test_any_of_passes_with_either_goal(tmp_path):
    from inteliplan.runtime.contract import parse_reply
    from inteliplan.runtime.symbolic_world import evaluate_plan

    task = _one(tmp_path, start=TWO_SODAS, goal={"any_of": [{"at": [["coke", "user"]]}, {"at": [["pepsi", "user"]]}]})
    assert len(task.goals) == 2

    def passes(plan):
        return [evaluate_plan(K, task.start, parse_reply("<robot>: " + plan), g).ok for g in task.goals]

    assert passes("go(far_counter), pick(coke), go(user), place(coke, user)") == [True, False]
    assert passes("go(table), pick(pepsi), go(user), place(pepsi, user)") == [False, True]
    assert passes("go(table), pick(pepsi), go(trash), place(pepsi, trash)") == [False, False]


def test_any_of_keeps_the_shared_conditions(tmp_path):
    goal = {"closed": ["drawer"], "any_of": [{"at": [["coke", "drawer"]]}, {"at": [["pepsi", "drawer"]]}]}
    task = _one(tmp_path, start=TWO_SODAS, goal=goal)
    assert [g.closed for g in task.goals] == [("drawer",), ("drawer",)]
    assert [g.at for g in task.goals] == [(("coke", "drawer"),), (("pepsi", "drawer"),)]


def test_visits_any_order(tmp_path):
    from inteliplan.runtime.contract import parse_reply
    from inteliplan.runtime.symbolic_world import evaluate_plan

    task = _one(tmp_path, goal={"visits": ["table", "far_counter"]})
    goal = task.goals[0]

    def ok(plan):
        return evaluate_plan(K, task.start, parse_reply("<robot>: " + plan), goal).ok

    assert ok("go(far_counter), go(table)") and ok("go(table), go(far_counter)")
    assert not ok("go(table)")
    assert "did not go to far_counter" in evaluate_plan(K, task.start, parse_reply("<robot>: go(table)"), goal).reason


def test_an_opened_goal_wants_the_container_left_open(tmp_path):
    from inteliplan.runtime.contract import parse_reply
    from inteliplan.runtime.symbolic_world import evaluate_plan

    task = _one(tmp_path, goal={"opened": ["drawer"]})
    assert task.goals[0].opened == ("drawer",)
    assert evaluate_plan(K, task.start, parse_reply("<robot>: go(drawer), open(drawer)"), task.goals[0]).ok
    assert not evaluate_plan(K, task.start, parse_reply("<robot>: go(drawer)"), task.goals[0]).ok


def test_counts_are_instances_of_the_start_state(tmp_path):
    start = {"objects": [{"name": "coke_1", "at": "far_counter"}, {"name": "coke_2", "at": "table"}]}
    task = _one(tmp_path, start=start, goal={"at": [["coke_1", "user"], ["coke_2", "user"]]})
    assert task.goals[0].touches == ("coke_1", "coke_2")


def test_old_task_files_load_unchanged():
    from pathlib import Path

    for name in ("kitchen_tasks.jsonl", "saycan_families.jsonl", "saycan_families_dev.jsonl"):
        assert load_tasks(Path(__file__).resolve().parents[2] / "examples" / name, K)


@pytest.mark.parametrize("changes,pattern", [
    ({"goal": {"any_of": []}}, r":1: expected goal.any_of: a non-empty list of goals"),
    ({"goal": {"any_of": {"at": []}}}, r"goal.any_of: a list, not dict"),
    ({"goal": {"any_of": [{"at": [["coke", "user"]]}, "coke"]}}, r"goal.any_of\[1\]: an object, not str"),
    ({"goal": {"any_of": [{"at": [["pepsi", "user"]]}]}}, r"goal.any_of\[0\].at\[0\]\[0\]: a start object"),
    ({"goal": {"any_of": [{"holdng": "coke"}]}}, r"goal.any_of\[0\].holdng: one of the keys .*closest: holding"),
    ({"goal": {"any_of": [{"any_of": []}]}}, r"goal.any_of\[0\].any_of: one of the keys"),
    ({"goal": {"visits": ["the table"]}}, r"goal.visits\[0\]: a location of this template, not 'the table'"),
    ({"goal": {"visits": "table"}}, r"goal.visits: a list, not str"),
    ({"goal": {"at": [["coke", "user"]], "robot": "user"}}, r"goal.robot: one of the keys"),
    ({"guidance": "the left one"}, r"guidance: a list, not str"),
    ({"guidance": ["", "x"]}, r"guidance\[0\]: a non-empty string"),
    ({"family": 3}, r"family: a non-empty string"),
    ({"start": {"robot": {"at": "home", "holdng": "coke"}, "objects": []}},
     r"start.robot.holdng to be one of the keys .*did you mean 'holding'"),
    ({"start": {"robot": "home", "objects": []}}, r"start.robot to be an object, not str"),
    ({"start": {"objects": [{"name": "coke", "at": "table", "hiden": True}]}},
     r"start.objects\[0\].hiden to be one of the keys .*did you mean 'hidden'"),
    ({"start": {"objects": [{"name": "coke", "at": "table"}, {"name": "coke", "at": "bowl"}]}},
     r"start.objects\[1\].name used once"),
    ({"start": {"objects": [{"name": "coke", "at": "table"}], "open": "drawer"}}, r"start.open to be a list"),
])
def test_goal_and_start_errors_give_line_and_field(tmp_path, changes, pattern):
    with pytest.raises(DataError, match=pattern):
        _one(tmp_path, **changes)


def test_missing_task_file(tmp_path):
    with pytest.raises(DataError, match=r"nope.jsonl:0: expected an existing task file"):
        load_tasks(tmp_path / "nope.jsonl", K)


def test_benchmark_files_cover_the_families():
    from collections import Counter
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "examples"
    main, dev = (load_tasks(root / n, K) for n in ("saycan_families.jsonl", "saycan_families_dev.jsonl"))
    families = Counter(t.family for t in main)
    assert len(main) >= 120 and len(dev) >= 40
    assert all(families[f] >= 15 for f in ("single_primitives", "noun_synonyms", "verb_synonyms",
                                            "structured_language", "embodiment", "crowd_sourced", "long_horizon"))
    assert families["drawer"] > 0 and all(t.guidance for t in main + dev)
    # The dev file is the one to look at while working: it shares no instruction with the benchmark.
    assert not {t.instruction.lower() for t in main} & {t.instruction.lower() for t in dev}
