"""Compare the replies of two eval runs query by query (a refactor must not change one).

    .venv/bin/python bench/compare_replies.py OLD/results.csv NEW/results.csv
    .venv/bin/python bench/compare_replies.py OLD/tasks_summary.json NEW/tasks_summary.json

Prints each query whose reply differs and exits 1 if any does. The split rows are matched by
split, part and position, as `inteliplan eval` writes them in the dataset's order; a task file's
by task id, its replies of every round and its final status (with the person, and without).
"""

from __future__ import annotations

import csv
import json
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.inputs import exit_code  # noqa: E402


def rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def task_replies(path: Path) -> dict[tuple, str]:
    summary = json.loads(path.read_text())
    return {(system, t["id"]): repr((t["replies"], t["status"], t.get("solo_why"), t.get("why")))
            for system, tasks in summary["results"].items() for t in tasks}


def keyed(table: list[dict]) -> dict[tuple, str]:
    seen: Counter = Counter()
    out = {}
    for r in table:
        k = (r["system"], r["split"], r["part"])
        out[(*k, seen[k])] = r["got"]
        seen[k] += 1
    return out


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    read = task_replies if sys.argv[1].endswith(".json") else lambda p: keyed(rows(p))
    old, new = (read(Path(p)) for p in sys.argv[1:])
    if old.keys() != new.keys():
        print(f"the runs cover different queries: {len(old)} against {len(new)}")
        return 1
    differ = [k for k in old if old[k] != new[k]]
    for k in differ:
        print(f"{k}: {old[k]!r} -> {new[k]!r}")
    print(f"{len(old)} queries, {len(differ)} replies differ")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/compare_replies.py"))
