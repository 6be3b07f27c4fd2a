"""What the strict symbolic world changes in a score: the first-round plans of an eval run,
scored from each task's start in the strict world (a pick where its object stands, a place at
its target) and in the world before it (a pick and a place walk there by themselves).

    .venv/bin/python bench/strict_world.py --tasks examples/saycan_families_dev.jsonl \
        --template kitchen --summary OUT/tasks_summary.json

`OUT` is an `inteliplan eval --tasks ... --world symbolic` folder; the replies scored are the
ones the run without a person planned first (its own run under `choose`). Prints the plan rate
both ways over the same replies, and the tasks whose plan passes only the world before.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    from inteliplan.evaluation.tasks import load_tasks
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.symbolic_world import evaluate_plan
    from inteliplan.runtime.template import load_template

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", type=Path, required=True)
    p.add_argument("--template", default="kitchen")
    p.add_argument("--summary", type=Path, required=True, help="an eval folder's tasks_summary.json")
    p.add_argument("--system", default="ours")
    args = p.parse_args(argv)
    template = load_template(args.template)
    tasks = {t.id: t for t in load_tasks(args.tasks, template)}
    rows = json.loads(args.summary.read_text())["results"][args.system]
    passes = {True: 0, False: 0}
    only_before = []
    for row in rows:
        task = tasks[row["id"]]
        replies = row.get("solo_replies") or row["replies"]
        reply = C.parse_reply(replies[0]) if replies else None
        if task.expect not in (None, "plan") or not isinstance(reply, C.Plan):
            continue
        ok = {strict: any(evaluate_plan(template, task.start, reply, g, strict).ok for g in task.goals)
              for strict in (True, False)}
        for strict in ok:
            passes[strict] += ok[strict]
        if ok[False] and not ok[True]:
            only_before.append(f"{row['id']}: {replies[0]}")
    n = len(rows)
    print(f"first-round plan %, {n} tasks: strict world {100 * passes[True] / n:.1f}, "
          f"world before {100 * passes[False] / n:.1f}")
    for line in only_before:
        print(f"  passes only the world before: {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
