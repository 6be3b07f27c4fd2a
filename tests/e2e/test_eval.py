"""A small end-to-end evaluation with the real model and the shipped adapter."""

import json
from pathlib import Path

import pytest

from inteliplan.datagen.generate import SPLITS, DatagenConfig, generate
from inteliplan.evaluation.evaluate import evaluate, evaluate_tasks

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def kitchen_data(tmp_path_factory):
    return generate(DatagenConfig("kitchen", tmp_path_factory.mktemp("k") / "ds", seed=5, size=20, eval_size=1))


def test_eval_on_splits_writes_the_report(kitchen_data, tmp_path):
    summary = evaluate(kitchen_data, tmp_path / "r", ["ours"], None, None, limit=1, shots=3, command="test")
    t2 = summary["ours"]["table2"]
    assert set(t2) == {"seen_cmd-seen_obj", "seen_cmd-unseen_obj", "unseen_cmd-seen_obj", "unseen_cmd-unseen_obj",
                       "unseen_words"}
    assert all(v["w/o failure"] is not None for v in t2.values())
    report = (tmp_path / "r" / "report.md").read_text()
    assert "Table II" in report and "Command: `test`" in report and "sha256" in report
    assert (tmp_path / "r" / "fig4.png").stat().st_size > 1000
    rows = (tmp_path / "r" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * len(SPLITS)  # --limit 1: one query per split part


def test_eval_on_a_task_file(tmp_path):
    lines = (ROOT / "examples" / "kitchen_tasks.jsonl").read_text().splitlines()
    tasks = tmp_path / "tasks.jsonl"
    tasks.write_text("\n".join(lines[6:9]) + "\n")  # three fetch-me tasks
    summary = evaluate_tasks(tasks, "kitchen", tmp_path / "t", ["ours"], None, None, "test")
    assert summary["ours"]["n"] == 3
    data = json.loads((tmp_path / "t" / "tasks_summary.json").read_text())
    assert len(data["results"]["ours"]) == 3
    assert "sha256" in data["adapters"]["ours"]  # which adapter planned, as the splits' report says
    assert summary["ours"]["plan"] >= 66.0  # plain fetch-me tasks: at most one miss
