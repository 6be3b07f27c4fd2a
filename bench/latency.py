"""Planner latency on requests outside the templates: the bounded planner beside the unbounded one.

    .venv/bin/python bench/latency.py [--tasks FILE ...] [--load N] [--omp-wait passive|active]

Runs every task of the stress set (`bench/stress_tasks.jsonl`) and the real-request dev
benchmark (`examples/saycan_families_dev.jsonl`) on the symbolic kitchen, under three configs in the
same process, task by task: as shipped (the progress rules, the search's forward budget and the
time budgets of the search and of the whole reply on), without the time budgets, and with all off
(`PlannerConfig(progress=False, search_forwards=None, search_seconds=None, reply_seconds=None)`,
the planner as it was before them). Prints the
planner time per query (p50 / p90 / p99 / max), the plan rate, and the ratio of the unbounded
to the shipped planner. `--load N` starts N busy processes of its own beside it (each stops
after at most `--load-s` seconds, and all are stopped at the end), to show what a shared
onboard computer does to the figures.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.inputs import exit_code  # noqa: E402
from inteliplan.runtime.threads import quiet_openmp  # noqa: E402

DEFAULT_TASKS = [ROOT / "bench" / "stress_tasks.jsonl", ROOT / "examples" / "saycan_families_dev.jsonl"]


def busy(seconds: float) -> None:
    """A CPU-bound process standing in for perception or control: it spins until its time is up."""
    end, x = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        x = (x * 31 + 7) % 1_000_003


def start_load(n: int, seconds: float) -> list[mp.Process]:
    procs = [mp.get_context("spawn").Process(target=busy, args=(seconds,), daemon=True) for _ in range(n)]
    for p in procs:
        p.start()
    return procs


def run(planner, tasks, configs: dict) -> tuple[dict[str, list], list, dict[str, int]]:
    """Each task under each planner config in turn, so that warm-up, other work on the machine
    and the clock's drift fall on all configs alike (one config after another favoured the
    later ones: the first run's max came out 1.5x the same config's run later). The first task
    runs once unrecorded first. Returns the scores per config and the unbounded one's queries."""
    from tqdm import tqdm

    from inteliplan.evaluation.scoring import score_task

    query = planner.query
    seen, recorded = watch(query)
    planner.cfg = configs["bounded (shipped)"]
    score_task(planner, tasks[0], "symbolic")  # warm-up: caches, graphs, page faults
    results: dict[str, list] = {name: [] for name in configs}
    cut = dict.fromkeys(configs, 0)
    queries = {name: counted(recorded if name == "unbounded" else query, cut, name) for name in configs}
    for task in tqdm(tasks, desc="tasks", unit="task", file=sys.stderr, leave=False):
        for name, cfg in configs.items():
            planner.cfg, planner.query = cfg, queries[name]
            results[name].append(score_task(planner, task, "symbolic"))
    planner.query = query
    return results, seen, cut


def counted(query, cut: dict, name: str):
    """`query`, counting in `cut[name]` the replies the reply's time budget cut."""
    def wrapped(inputs, constrained=None, on_text=None):
        result = query(inputs, constrained, on_text)
        cut[name] += result.stopped == "timeout"
        return result

    return wrapped


def watch(query):
    """A list of each query's inputs and reply, and `query` wrapped to append to it."""
    seen = []

    def recorded(inputs, constrained=None, on_text=None):
        result = query(inputs, constrained, on_text)
        seen.append((inputs, result.reply))
        return result

    return seen, recorded


def progress_cuts(seen: list, template):
    """For each plan, the first progress rule it breaks (`Preconditions.progress_problem`)."""
    from collections import Counter

    from inteliplan.runtime import contract as C
    from inteliplan.runtime.contract.round import Preconditions

    cuts, plans = Counter(), 0
    for inputs, reply in seen:
        if not isinstance(reply, C.Plan):
            continue
        plans += 1
        pre = Preconditions.for_round(inputs, template)
        for a in reply.actions:
            problem = pre.progress_problem(a.skill, a.args)
            if problem:
                cuts[problem] += 1
                break
            pre = pre.after(a.skill, a.args)
        else:
            if pre.last == "turn":
                cuts["ends on a turn"] += 1
    return cuts, plans


def row(name: str, scores: list) -> str:
    from inteliplan.evaluation.reports import percentiles

    q = percentiles([x for s in scores for x in s.queries_s])
    plans = 100 * sum(s.solo_plan_ok for s in scores) / len(scores)
    return f"| {name} | {q['n']} | {q['p50']:.2f} | {q['p90']:.2f} | {q['p99']:.2f} | {q['max']:.2f} | {plans:.0f} |"


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", type=Path, nargs="+", default=DEFAULT_TASKS)
    p.add_argument("--load", type=int, default=0, help="busy processes to run beside the planner")
    p.add_argument("--load-s", type=float, default=900.0, help="each busy process stops after this long")
    p.add_argument("--omp-wait", choices=("passive", "active"), default="passive",
                   help="OpenMP's wait policy (passive is what `inteliplan` sets)")
    p.add_argument("--threads", type=int, default=None, help="planner threads (default: the usable cores)")
    p.add_argument("--search-forwards", type=int, default=None,
                   help="the bounded planner's search budget (forwards per query; default: the shipped one)")
    p.add_argument("--search-seconds", type=float, default=None,
                   help="the bounded planner's time budget per query (default: the shipped one)")
    p.add_argument("--reply-seconds", type=float, default=None,
                   help="the bounded planner's hard budget for the whole reply (default: the shipped one)")
    p.add_argument("--adapter", default=None, help="adapter folder (default: the shipped one)")
    return p.parse_args()


def planner_configs(args) -> dict:
    """The shipped planner (with any budget the flags set), it without the time budget, and the
    unbounded one."""
    from inteliplan.runtime.planner import PlannerConfig

    budget = {} if args.search_forwards is None else {"search_forwards": args.search_forwards}
    if args.search_seconds is not None:
        budget["search_seconds"] = args.search_seconds
    if args.reply_seconds is not None:
        budget["reply_seconds"] = args.reply_seconds
    untimed = {"search_seconds": None, "reply_seconds": None}
    return {"bounded (shipped)": PlannerConfig(threads=args.threads, **budget),
            "no time budget": PlannerConfig(threads=args.threads, **{**budget, **untimed}),
            "unbounded": PlannerConfig(threads=args.threads, progress=False, search_forwards=None, **untimed)}


def report(args, files: dict, results: dict, cuts, plans: int) -> None:
    import torch

    from inteliplan.evaluation.reports import percentiles
    from inteliplan.runtime.threads import usable_cores

    tasks = sum(len(ts) for ts in files.values())
    print(f"{tasks} tasks ({', '.join(str(f.relative_to(ROOT)) for f in args.tasks)}), symbolic kitchen; "
          f"{args.load} busy processes beside; OpenMP wait {args.omp_wait}; torch threads {torch.get_num_threads()} "
          f"of {usable_cores()} usable cores")
    print("\n| planner, tasks | queries | p50 s | p90 s | p99 s | max s | plan % (without a person) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, scores in results.items():
        print(row(f"{name}, all", scores))
        ids = iter(scores)
        for file, ts in files.items():
            print(row(f"{name}, {file}", [next(ids) for _ in ts]))
    print("\nWhat the progress rules cut, on the unbounded planner's plans (the first rule each breaks):")
    for rule, n in cuts.most_common():
        print(f"  {rule}: {n} of {plans} plans")
    keys = ("p50", "p90", "p99", "max")
    a, b = ({k: percentiles([x for s in results[n] for x in s.queries_s])[k] for k in keys}
            for n in ("unbounded", "bounded (shipped)"))
    print("\nratio unbounded / bounded: " + ", ".join(f"{k} {a[k] / b[k]:.2f}x" for k in keys))


def main() -> int:
    args = parse_args()
    quiet_openmp(args.omp_wait)  # before torch loads

    from inteliplan.evaluation.tasks import load_tasks
    from inteliplan.runtime.planner import Planner
    from inteliplan.runtime.template import load_template

    template = load_template("kitchen")
    files = {f.name: load_tasks(f, template) for f in args.tasks}
    tasks = [t for ts in files.values() for t in ts]
    configs = planner_configs(args)
    planner = Planner.load(template, adapter=args.adapter or "default", cfg=configs["bounded (shipped)"])
    load = start_load(args.load, args.load_s)
    try:
        results, seen, cut = run(planner, tasks, configs)
        cuts, plans = progress_cuts(seen, template)
    finally:
        for proc in load:
            proc.terminate()
            proc.join()
    report(args, files, results, cuts, plans)
    print("replies cut by the reply's time budget (a planner failure each): "
          + ", ".join(f"{name} {n}" for name, n in cut.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/latency.py"))
