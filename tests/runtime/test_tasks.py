import json

import pytest

from runtime.errors import DataError
from runtime.tasks import load_tasks
from runtime.template import load_template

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
    assert len(tasks) >= 20 and tasks[0].goal.holding == "coke"


@pytest.mark.parametrize("mutate,pattern", [
    (lambda t: t["start"]["objects"][0].__setitem__("name", "cokee"),
     r"tasks.jsonl:2: expected start.objects\[0\].name: an object of this template, not 'cokee' \(closest: coke"),
    (lambda t: t["start"]["objects"][0].__setitem__("at", "far counter"),
     r":2: expected start.objects\[0\].at: a location of this template, not 'far counter' \(closest: far_counter"),
    (lambda t: t["goal"].__setitem__("at", [["pepsi", "user"]]), r"goal.at\[0\]\[0\]: a start object"),
    (lambda t: t.__setitem__("goal", {}), r"goal: at least one of"),
    (lambda t: t.__setitem__("expect", "confusion"), r"expect: 'plan' or a failure category"),
    (lambda t: t.__setitem__("colour", "red"), r"colour: one of the task keys"),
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
