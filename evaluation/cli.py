"""Arguments of `inteliplan eval`."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from inteliplan.runtime.plan_cli import add_ambiguity_flag, add_weights_flag, planner_options

SYSTEMS = ("ours", "ours-unconstrained", "prompt")
EVAL_KIND = "inteliplan-eval"
# An eval folder written before eval wrote a manifest holds one of these.
EVAL_FILES = ("report.md", "summary.json", "tasks_report.md", "tasks_summary.json", "errors.txt")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", type=Path, default=None, help="a datagen output folder (with eval/)")
    p.add_argument("--tasks", type=Path, default=None, help="a task file (JSONL, schema in the README)")
    p.add_argument("--template", default="hsr", help="the template a task file refers to")
    p.add_argument("--out", type=Path, required=True,
                   help="report folder: new, empty, or an earlier eval's (else --force)")
    p.add_argument("--force", action="store_true", help="write into a folder eval did not write")
    p.add_argument("--systems", nargs="+", choices=SYSTEMS, default=list(SYSTEMS))
    p.add_argument("--base", default=None,
                   help="a .gguf file, an HF folder, or a name: smollm2-135m (the default), gemma3-270m")
    p.add_argument("--adapter", default=None, help="adapter folder (default: the shipped one)")
    add_weights_flag(p)
    p.add_argument("--limit", type=int, default=None, help="samples per split part")
    p.add_argument("--shots", type=int, default=3, help="few-shot samples for the prompt baseline")
    add_ambiguity_flag(p)  # task files: the policy without a person; with one, the person is asked
    p.add_argument("--world", choices=("mujoco", "symbolic"), default="mujoco",
                   help="where task-file plans execute (the splits are scored symbolically either way)")


def run(args: argparse.Namespace) -> int:
    from inteliplan.evaluation.evaluate import evaluate, evaluate_tasks
    from inteliplan.evaluation.scoring import SPLITS
    from inteliplan.runtime.errors import ConfigError

    command = "inteliplan " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    from inteliplan.runtime.outputs import prepare_output

    if (args.data is None) == (args.tasks is None):
        raise ConfigError("eval: give exactly one of --data DIR or --tasks FILE")
    args.out = prepare_output(args.out, EVAL_KIND, args.force, own=EVAL_FILES)
    if args.tasks:
        summary = evaluate_tasks(args.tasks, args.template, args.out, args.systems, args.base, args.adapter,
                                 command, args.world, args.weights, planner_options(args),
                                 args.ambiguity)
        for system, s in summary.items():
            print(f"{system:10s} ambiguity without a person: {s['ambiguity']['solo']}, with a person: "
                  f"{s['ambiguity']['person']}")
            for family, f in s["by_family"].items():
                print(f"{system:10s} {family:20s} tasks={f['n']:3d}  without a person: plan={f['solo_plan_ok']:5.1f} "
                      f"execute={f['solo_execute_ok']:5.1f}  with a person: plan={f['plan_ok']:5.1f} "
                      f"execute={f['execute_ok']:5.1f}")
            t = s["planner_query_s"]
            print(f"{system:10s} planner query s: p50={t['p50']:.2f} p90={t['p90']:.2f} p99={t['p99']:.2f} "
                  f"max={t['max']:.2f} ({t['n']} queries)")
            print(f"{system:10s} status success with a failed goal: {len(s['false_success'])} (must be 0)"
                  + (f": {', '.join(s['false_success'])}" if s["false_success"] else ""))
            if s["errors"]:
                print(f"{system:10s} tasks that raised an error: {len(s['errors'])}: {', '.join(s['errors'])} "
                      f"(tracebacks: {args.out / 'errors.txt'})")
        print(f"report: {args.out / 'tasks_report.md'}")
        return 0
    summary = evaluate(args.data, args.out, args.systems, args.base, args.adapter, args.limit,
                       args.shots, command, weights=args.weights, options=planner_options(args))
    for system, s in summary.items():
        for split in SPLITS:
            t = s["table2"][split]
            print(f"{system:20s} {split:24s} " + "  ".join(
                f"{k}={'n/a' if v is None else f'{v:.1f}'}" for k, v in t.items()))
    print(f"report: {args.out / 'report.md'}")
    return 0
