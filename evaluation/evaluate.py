"""`inteliplan eval`: the paper's planning metrics on datagen's splits, scored by goal.

A plan is right when the symbolic executor of the skills (the one the planner validates with)
reaches the sample's goal from its start state without an invalid step and without side effects
the request did not ask for. A message is right when the contract's classifier recovers the
expected failure category and names the expected object(s).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import statistics
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from inteliplan.runtime import contract as C
from inteliplan.runtime.errors import DataError
from inteliplan.runtime.planner import Planner, PlannerConfig, PlanResult
from inteliplan.runtime.symbolic_world import Goal, WorldState, evaluate_plan, goal_problems, visited_places
from inteliplan.runtime.template import load_template

SPLITS = tuple(f"{c}_cmd-{o}_obj" for c in ("seen", "unseen") for o in ("seen", "unseen"))
PARTS = ("planning", "explanation", "recovery")


@dataclass
class Scored:
    split: str
    part: str
    family: str
    category: str | None
    ok: bool
    why: str
    expected: str
    got: str
    timings: dict = field(default_factory=dict)


def score(template, meta: dict, result: PlanResult) -> tuple[bool, str]:
    if result.reply is None:
        return False, f"planner failure: {result.error}"
    if meta["reply_kind"] == "plan":
        if not isinstance(result.reply, C.Plan):
            return False, "a message where a plan was expected"
        outcome = evaluate_plan(template, WorldState.from_dict(meta["start"]), result.reply,
                                Goal.from_dict(meta["goal"]))
        return outcome.ok, outcome.reason
    if not isinstance(result.reply, C.Message):
        return False, "a plan where a message to the person was expected"
    got = C.classify_message(result.reply.text)
    want = C.classify_message(C.parse_reply(meta["expected"]).text)
    if got.category != want.category:
        return False, f"category {got.category}, expected {want.category}"
    if set(got.objects) != set(want.objects):
        return False, f"names {list(got.objects)}, expected {list(want.objects)}"
    return True, ""


def read_split(path: Path, limit: int | None) -> list[dict]:
    rows = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        try:
            rows.append(json.loads(line)["meta"])
        except (json.JSONDecodeError, KeyError):
            raise DataError(str(path), n, 'a JSON object with a "meta" record') from None
    if not limit or limit >= len(rows):
        return rows
    step = len(rows) / limit  # evenly spaced, so that a limited run still covers every family
    return [rows[int(i * step)] for i in range(limit)]


def few_shots(data_dir: Path, k: int) -> tuple[list[dict], ...]:
    """The paper's prompt baseline: k samples from train.jsonl in the same format."""
    rows = [json.loads(line) for line in (data_dir / "train.jsonl").read_text().splitlines()]
    picked, families = [], set()
    for r in rows:  # one per family first, so that the shots show plans and messages
        if r["meta"]["family"] not in families and len(picked) < k:
            picked.append(r["messages"])
            families.add(r["meta"]["family"])
    return tuple(picked)


def run_system(planner: Planner, data_dir: Path, name: str, constrained: bool,
               limit: int | None) -> list[Scored]:
    template = planner.template
    todo = [(s, p, m) for s in SPLITS for p in PARTS
            for m in read_split(data_dir / "eval" / s / f"{p}.jsonl", limit)]
    out: list[Scored] = []
    bar = tqdm(todo, desc=f"eval {template.name} {name}", unit="query", file=sys.stderr)
    for split, part, meta in bar:
        result = planner.query(C.PromptInputs.from_dict(meta["inputs"]), constrained=constrained)
        ok, why = score(template, meta, result)
        out.append(Scored(split, part, meta["family"], meta["category"], ok, why, meta["expected"],
                          result.text, result.timings))
        bar.set_postfix(success=f"{sum(s.ok for s in out) / len(out):.0%}")
    return out


def rate(rows: list[Scored]) -> float | None:
    return 100.0 * sum(r.ok for r in rows) / len(rows) if rows else None


def summarize(results: dict[str, list[Scored]]) -> dict:
    summary: dict = {}
    for system, rows in results.items():
        by = defaultdict(list)
        for r in rows:
            by[("part", r.split, r.part)].append(r)
            by[("category", r.part, r.category or r.family)].append(r)
            by[("family", r.family, "")].append(r)
        q = [r.timings["planner_s"] for r in rows]
        summary[system] = {
            "table2": {s: {"w/o failure": rate(by[("part", s, "planning")]),
                           "explanation": rate(by[("part", s, "explanation")]),
                           "recovery": rate(by[("part", s, "recovery")]),
                           "w/ failure": rate(by[("part", s, "explanation")] + by[("part", s, "recovery")])}
                       for s in SPLITS},
            "explanation_by_category": {k[2]: rate(v) for k, v in sorted(by.items())
                                        if k[0] == "category" and k[1] == "explanation"},
            "recovery_by_category": {k[2]: rate(v) for k, v in sorted(by.items())
                                     if k[0] == "category" and k[1] == "recovery"},
            "by_family": {k[1]: rate(v) for k, v in sorted(by.items()) if k[0] == "family"},
            "planner_s": {"median": statistics.median(q), "p95": sorted(q)[int(0.95 * (len(q) - 1))],
                          **percentiles(q)} if q else None,
        }
    return summary


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.1f}"


def report_markdown(template: str, summary: dict, results: dict[str, list[Scored]], info: dict) -> str:
    lines = [f"# InteLiPlan evaluation: template `{template}`", "",
             f"Command: `{info['command']}`", "",
             f"Base: {info['base']}  ", f"Adapter: {info['adapter']}  ", f"Weights: {info['weights']}  ",
             f"Dataset manifest sha256: {info['dataset_sha256']}  ", f"Seed: {info['seed']}  ",
             f"Wall time: {info['wall_s']:.0f} s on this machine", "",
             "## Table II: task planning success (%)", "",
             "| scenario | system | w/o failure | w/ failure | explanation | recovery |",
             "|---|---|---:|---:|---:|---:|"]
    for split in SPLITS:
        for system, s in summary.items():
            t = s["table2"][split]
            lines.append(f"| {split} | {system} | {_fmt(t['w/o failure'])} | {_fmt(t['w/ failure'])} | "
                         f"{_fmt(t['explanation'])} | {_fmt(t['recovery'])} |")
    for title, key in (("Fig. 4: failure explanation by category (%)", "explanation_by_category"),
                       ("Fig. 5: failure recovery by category (%)", "recovery_by_category"),
                       ("Planning success by family (%)", "by_family")):
        cats = sorted({c for s in summary.values() for c in s[key]})
        lines += ["", f"## {title}", "", "| | " + " | ".join(summary) + " |",
                  "|---|" + "---:|" * len(summary)]
        lines += [f"| {c} | " + " | ".join(_fmt(s[key].get(c)) for s in summary.values()) + " |"
                  for c in cats]
    lines += ["", "## Table V: planner query time (s)", "", "| system | p50 | p90 | p99 | max | queries |",
              "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {n} | {t['p50']:.2f} | {t['p90']:.2f} | {t['p99']:.2f} | {t['max']:.2f} | {t['n']} |"
              for n, s in summary.items() if (t := s["planner_s"])]
    lines += ["", "Vision and feasibility come from the split's recorded inputs here, so only the "
              "planner is timed; execution success needs the MuJoCo world.", ""]
    for system, rows in results.items():
        bad = [r for r in rows if not r.ok][:40]
        lines += [f"## Failing replies: {system} ({sum(not r.ok for r in rows)} of {len(rows)})", ""]
        lines += [f"- `{r.split}/{r.part}/{r.family}`: got `{r.got}`; expected `{r.expected}`; {r.why}"
                  for r in bad]
        lines.append("")
    return "\n".join(lines)


def plot_categories(summary: dict, key: str, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cats = sorted({c for s in summary.values() for c in s[key]})
    fig, ax = plt.subplots(figsize=(max(6, 1.4 * len(cats)), 4))
    width = 0.8 / max(1, len(summary))
    for i, (system, s) in enumerate(summary.items()):
        ax.bar([j + i * width for j in range(len(cats))], [s[key].get(c) or 0 for c in cats], width,
               label=system)
    ax.set_xticks([j + width * (len(summary) - 1) / 2 for j in range(len(cats))], cats, rotation=20)
    ax.set(ylabel="success (%)", ylim=(0, 105), title=title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mark_eval_folder(out: Path) -> None:
    """The manifest that says eval wrote this folder, so that a later eval may write it again."""
    (out / "manifest.json").write_text(json.dumps({"kind": "inteliplan-eval"}) + "\n")


def write_outputs(out: Path, template: str, results: dict[str, list[Scored]], info: dict) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(results)
    mark_eval_folder(out)
    (out / "report.md").write_text(report_markdown(template, summary, results, info))
    (out / "summary.json").write_text(json.dumps({"info": info, "summary": summary}, indent=2))
    with (out / "results.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["system", "split", "part", "family", "category", "ok", "why", "expected", "got",
                    "planner_s"])
        for system, rows in results.items():
            for r in rows:
                w.writerow([system, r.split, r.part, r.family, r.category, r.ok, r.why, r.expected, r.got,
                            f"{r.timings.get('planner_s', 0):.3f}"])
    plot_categories(summary, "explanation_by_category", "Failure explanation (Fig. 4)", out / "fig4.png")
    plot_categories(summary, "recovery_by_category", "Failure recovery (Fig. 5)", out / "fig5.png")
    return summary


def evaluate(data_dir: Path, out: Path, systems: list[str], base: str | None, adapter: str | None,
             limit: int | None, shots: int, command: str, seed: int = 0, weights: str = "int4",
             options: dict | None = None) -> dict:
    """`options`: PlannerConfig fields beyond `weights` (the search's time budget)."""
    manifest = json.loads((data_dir / "manifest.json").read_text())
    template = load_template(manifest["template"])
    started = time.perf_counter()
    results: dict[str, list[Scored]] = {}
    cfg = PlannerConfig(weights=weights, **(options or {}))
    tuned = Planner.load(template, base, adapter or "default", cfg) if {"ours", "ours-unconstrained"} & set(
        systems) else None
    for system in systems:
        if system in ("ours", "ours-unconstrained"):
            results[system] = run_system(tuned, data_dir, system, system == "ours", limit)
        elif system == "prompt":
            bare = Planner.load(template, base, None, cfg)
            bare.shots = few_shots(data_dir, shots)
            results[system] = run_system(bare, data_dir, system, False, limit)
    lm = (tuned or bare).lm
    info = {"command": command, "base": f"{lm.identity['name']} sha256 {lm.identity['sha256']}",
            "adapter": _adapter_info(tuned), "weights": weights, "search_seconds": cfg.search_seconds,
            "seed": seed, "limit_per_part": limit,
            "dataset_sha256": hashlib.sha256((data_dir / "manifest.json").read_bytes()).hexdigest(),
            "wall_s": time.perf_counter() - started}
    return write_outputs(out, template.name, results, info)


def _adapter_info(planner: Planner | None) -> str:
    if planner is None or planner.adapter is None:
        return "none"
    digest = planner.adapter.manifest["files"]["adapter_model.safetensors"]
    return f"{planner.adapter.folder} sha256 {digest}"


# --- task files (Table IV: plan and execute rates) ----------------------------------------------
class _Snapshots(list):
    """The symbolic state each round planned from, the names the world gave the task's objects
    in that round (MuJoCo's instances), and a way to read the final state."""

    def __init__(self, final):
        super().__init__()
        self.final = final
        self.names: list[dict[str, str]] = []

    def goal(self, i: int, goal: Goal) -> Goal:
        return _renamed(goal, self.names[i]) if i < len(self.names) else goal


def _renamed(goal: Goal, names: dict[str, str]) -> Goal:
    def n(o):
        return names.get(o, o) if o else o

    return replace(goal, at=tuple((n(o), loc) for o, loc in goal.at), holding=n(goal.holding),
                   touches=tuple(n(o) for o in goal.touches))


def _task_robot(template, task, world: str):
    from inteliplan.runtime.symbolic_robot import SymbolicRobot, scene_from_state

    if world == "symbolic":
        class Recording(SymbolicRobot):
            def observe(self, mentions):
                snapshots.append(self.world)  # the state each round plans from
                return super().observe(mentions)

        robot = Recording(template, task.start, set(task.hidden))
        snapshots = _Snapshots(lambda: robot.world)
        return robot, snapshots
    from inteliplan.runtime.sim.layout import load_layout
    from inteliplan.runtime.sim.mujoco_robot import MujocoRobot
    from inteliplan.runtime.sim.scene_setup import setup_scene

    class Watched(MujocoRobot):
        def observe(self, mentions):
            out = super().observe(mentions)
            # Plans are scored against the task's own flags as well as what placo found.
            state = self.symbolic_state(shown=True)
            shown = {n: self.shown(n) for n in self.sim.objects}
            snapshots.append(replace(state, unreachable=state.unreachable | {shown.get(n, n) for n in
                                                                             task.start.unreachable}))
            snapshots.names.append(shown)
            return out

    layout = load_layout(template.folder, tuple(template.locations))
    robot = Watched(template, setup_scene(scene_from_state(task.start, template, task.hidden), template, layout,
                                          f"task {task.id}", 0), 0)
    snapshots = _Snapshots(robot.symbolic_state)
    return robot, snapshots


@dataclass
class TaskScore:
    """One task, scored two ways: `solo_*` without a person (the first round alone; a question
    counts as no plan, as SayCan is scored), and `plan_ok`/`execute_ok` with the task's scripted
    person answering (the last plan)."""

    id: str
    family: str
    instruction: str
    plan_ok: bool
    execute_ok: bool
    solo_plan_ok: bool
    solo_execute_ok: bool
    status: str
    replies: list[str]
    why: str
    solo_why: str
    planner_s: float
    queries_s: list[float] = field(default_factory=list)  # each round's planner query


def _best_outcome(template, state: WorldState, raw_reply: str, goals) -> tuple[bool, str]:
    """Right when the plan meets any one of the goals; else the first goal's reason."""
    plan = C.parse_reply(raw_reply)
    outcomes = [evaluate_plan(template, state, plan, g) for g in goals]
    return (True, "") if any(o.ok for o in outcomes) else (False, outcomes[0].reason)


def _executed_places(template, snapshots: _Snapshots, rounds) -> frozenset[str]:
    """Where the robot stood while executing: each round's executed actions, replayed."""
    places: set[str] = set()
    for i, r in enumerate(rounds):
        if r.reply_kind == "plan" and i < len(snapshots):
            done = sum(1 for x in r.results if x["ok"])
            plan = C.Plan(C.parse_reply(r.raw_reply).actions[:done])
            places |= visited_places(template, snapshots[i], plan)
    return frozenset(places)


def _execution(template, task, snapshots: _Snapshots, rounds, status: str) -> tuple[bool, str]:
    visited = _executed_places(template, snapshots, rounds)
    final = snapshots.final()
    problems = [goal_problems(task.start, final, g, visited) for g in task.goals]
    # "done": the plan ran but moved nothing the request named; a goal of places can still hold.
    if status in ("success", "done") and any(not p for p in problems):
        return True, ""
    return False, "; ".join(problems[0]) or f"episode ended: {status}"


def score_task(planner: Planner, task, world: str = "mujoco") -> TaskScore:
    """One task: the planner's loop with the scripted guidance, in MuJoCo or on the symbolic robot.

    A plan is scored by goal from the state it was planned in (read back from the physics in
    MuJoCo); execution counts when the episode succeeds and the final state meets the goal.
    Without a person the first round decides; with one, the last plan."""
    from inteliplan.runtime.episode import ScriptedPerson, run_episode

    robot, snapshots = _task_robot(planner.template, task, world)
    episode = run_episode(planner, robot, task.instruction, ScriptedPerson(list(task.guidance)),
                          say=lambda s: None)
    robot.close()
    rounds = episode.rounds
    replies = [r.raw_reply for r in rounds]
    queries = [r.timings["planner_s"] for r in rounds]
    family = task.family or "tasks"
    if task.expect not in (None, "plan"):
        first = rounds[0] if rounds else None
        got = C.classify_message(C.parse_reply(first.raw_reply).text).category if (
            first and first.reply_kind == "message") else None
        ok = got == task.expect
        why = "" if ok else f"expected a {task.expect} message, got {got}"
        return TaskScore(task.id, family, task.instruction, ok, ok, ok, ok, episode.status, replies, why, why,
                         sum(queries), queries)
    def planned(i: int) -> tuple[bool, str]:  # round i's plan, scored from the state it planned in
        return _best_outcome(planner.template, snapshots[i], rounds[i].raw_reply,
                             [snapshots.goal(i, g) for g in task.goals])

    plans = [i for i, r in enumerate(rounds) if r.reply_kind == "plan"]
    plan_ok, why = planned(plans[-1]) if plans else (False, "no plan")
    solo_ok, solo_why = planned(0) if plans and plans[0] == 0 else (False, "no plan")
    execute_ok, exec_why = _execution(planner.template, task, snapshots, rounds, episode.status)
    # Without a person the episode ends after the first round: it executes only if that one did.
    solo_execute = execute_ok and len(rounds) == 1
    return TaskScore(task.id, family, task.instruction, plan_ok, execute_ok, solo_ok, solo_execute,
                     episode.status, replies, why or exec_why, solo_why or ("" if solo_execute else exec_why),
                     sum(queries), queries)


ANCHORS = ("Anchors (SayCan's 101 instructions, without a person): InteLiPlan paper (Mistral 7B) plan 83 / "
           "execute 82; SayCan (PaLM 540B) 84 / 74.")
WAYS = (("without a person", "solo_plan_ok", "solo_execute_ok"), ("with a person", "plan_ok", "execute_ok"))


def percentiles(values: list[float]) -> dict:
    """p50 / p90 / p99 / max (nearest rank), the figures a latency report needs."""
    v = sorted(values)

    def rank(q):
        return v[min(len(v) - 1, max(0, math.ceil(q * len(v)) - 1))]

    return {"p50": rank(0.5), "p90": rank(0.9), "p99": rank(0.99), "max": v[-1], "n": len(v)} if v else {}


def summarize_tasks(results: dict[str, list[TaskScore]]) -> dict:
    summary = {}
    for system, rows in results.items():
        families = list(dict.fromkeys(r.family for r in rows))
        groups = {f: [r for r in rows if r.family == f] for f in families} | {"all": rows}
        summary[system] = {
            "plan": rate_tasks(rows, "solo_plan_ok"), "execute": rate_tasks(rows, "solo_execute_ok"),
            "plan_with_person": rate_tasks(rows, "plan_ok"), "execute_with_person": rate_tasks(rows, "execute_ok"),
            "n": len(rows),
            "by_family": {f: {key: rate_tasks(g, key) for _, p, e in WAYS for key in (p, e)} | {"n": len(g)}
                          for f, g in groups.items()},
            "planner_query_s": percentiles([q for r in rows for q in r.queries_s]),
        }
    return summary


def tasks_markdown(tasks_file: Path, template_name: str, command: str, world: str, weights: str,
                   summary: dict, results: dict[str, list[TaskScore]], wall: dict[str, float]) -> str:
    systems = list(summary)
    lines = [f"# Task file evaluation: `{tasks_file}` on `{template_name}`", "", f"Command: `{command}`", "",
             f"Weights: {weights}  ", "Execution world: " + (
                 "mujoco (the simulated HSR: head-camera vision, placo reach, physics skills)" if world == "mujoco"
                 else "symbolic (the skills' preconditions and effects)") + "  ",
             "Wall time: " + ", ".join(f"{s} {t:.0f} s" for s, t in wall.items()), "",
             "## Table IV: plan and execute success by family (%)", "",
             "Without a person, a question counts as no plan (SayCan's scoring); with a person, the "
             "task's scripted guidance answers and the last plan is scored.", "",
             "| family | tasks | " + " | ".join(f"{s} {w} plan | {s} {w} execute" for s in systems
                                               for w, _, _ in WAYS) + " |",
             "|---|---:|" + "---:|" * (4 * len(systems))]
    families = list(next(iter(summary.values()))["by_family"])
    for f in families:
        cells = [f"{summary[s]['by_family'][f][k]:.0f}" for s in systems for _, p, e in WAYS for k in (p, e)]
        name = f"**{f}**" if f == "all" else f
        lines.append(f"| {name} | {summary[systems[0]]['by_family'][f]['n']} | " + " | ".join(cells) + " |")
    lines += ["", ANCHORS, "", "## Planner time per query (s)", "",
              "| system | queries | p50 | p90 | p99 | max |", "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {s} | {t['n']} | {t['p50']:.2f} | {t['p90']:.2f} | {t['p99']:.2f} | {t['max']:.2f} |"
              for s, v in summary.items() if (t := v["planner_query_s"])]
    for s, rows in results.items():
        bad = [r for r in rows if not (r.solo_plan_ok and r.solo_execute_ok and r.plan_ok and r.execute_ok)]
        lines += ["", f"## Failing tasks: {s} ({len(bad)} of {len(rows)} fail one way or the other)", ""]
        lines += [f"- `{r.id}` ({r.family}) {r.instruction!r}: {r.status}; replies {r.replies}; "
                  f"without a person: {'ok' if r.solo_plan_ok and r.solo_execute_ok else r.solo_why}; "
                  f"with a person: {'ok' if r.plan_ok and r.execute_ok else r.why}" for r in bad]
    return "\n".join(lines) + "\n"


def evaluate_tasks(tasks_file: Path, template_name: str, out: Path, systems: list[str], base, adapter,
                   command: str, world: str = "mujoco", weights: str = "int4", options: dict | None = None) -> dict:
    """`options`: PlannerConfig fields beyond `weights` (the search's time budget)."""
    from inteliplan.evaluation.tasks import load_tasks

    template = load_template(template_name)
    tasks = load_tasks(tasks_file, template)
    results: dict[str, list[TaskScore]] = {}
    wall: dict[str, float] = {}
    shared = PlannerConfig(weights=weights, **(options or {}))
    for system in systems:
        started = time.perf_counter()
        cfg = replace(shared, constrained=system == "ours")
        planner = Planner.load(template, base, None if system == "prompt" else (adapter or "default"), cfg)
        bar = tqdm(tasks, desc=f"tasks {system}", unit="task", file=sys.stderr)
        rows = []
        for task in bar:
            rows.append(score_task(planner, task, world))
            bar.set_postfix(plan=f"{rate_tasks(rows, 'solo_plan_ok'):.0f}%")
        results[system] = rows
        wall[system] = time.perf_counter() - started
    out.mkdir(parents=True, exist_ok=True)
    mark_eval_folder(out)
    summary = summarize_tasks(results)
    (out / "tasks_report.md").write_text(tasks_markdown(tasks_file, template_name, command, world, weights,
                                                        summary, results, wall))
    (out / "tasks_summary.json").write_text(json.dumps(
        {"command": command, "weights": weights, "search_seconds": shared.search_seconds, "world": world,
         "wall_s": wall, "summary": summary,
         "results": {s: [r.__dict__ for r in rows] for s, rows in results.items()}}, indent=2))
    return summary


def rate_tasks(rows: list[TaskScore], key: str) -> float:
    return 100.0 * sum(getattr(r, key) for r in rows) / len(rows) if rows else 0.0
