"""`inteliplan eval`: run the planners on datagen's splits or on a task file, score each reply
or episode by goal (`scoring`), and write the report folder (`reports`, `plots`)."""

from __future__ import annotations

import hashlib
import json
import sys
import time
import traceback
from dataclasses import replace
from pathlib import Path

from tqdm import tqdm

from inteliplan.evaluation.reports import mark_eval_folder, summarize_tasks, tasks_markdown, write_outputs
from inteliplan.evaluation.scoring import ERROR, PARTS, SPLITS, Scored, TaskScore, rate_tasks, score, score_task
from inteliplan.runtime import contract as C
from inteliplan.runtime.errors import ConfigError, DataError, InteLiPlanError
from inteliplan.runtime.planner import Planner, PlannerConfig
from inteliplan.runtime.template import load_template


def read_split(path: Path, limit: int | None) -> list[dict]:
    if not path.is_file():
        raise ConfigError(f"{path}: no such split file; `inteliplan datagen` 12 or later writes "
                          "eval/unseen_words: regenerate older datasets")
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


def _scored(planner: Planner, task, world: str, ambiguity: str, crashes: list[str]) -> TaskScore:
    """The task's score; where a task raises (a skill's bug in one scene), it fails with the error
    as its status, its traceback goes to `errors.txt`, and the other tasks still run. Bad input
    and the toolkit's own typed errors stop the run."""
    try:
        return score_task(planner, task, world, ambiguity)
    except InteLiPlanError:
        raise
    except Exception as e:  # noqa: BLE001 - one task's crash is that task's failure
        status = f"{ERROR}: {type(e).__name__}: {e}"
        crashes.append(f"task {task.id}: {status}\n{traceback.format_exc()}")
        tqdm.write(f"task {task.id} raised {type(e).__name__}: {e} (traceback in errors.txt)", file=sys.stderr)
        return TaskScore(task.id, task.family or "tasks", task.instruction, False, False, False, False, status, [],
                         status, status, 0.0, [], status)


def evaluate_tasks(tasks_file: Path, template_name: str, out: Path, systems: list[str], base, adapter,
                   command: str, world: str = "mujoco", weights: str = "int4", options: dict | None = None,
                   ambiguity: str | None = None) -> dict:
    """`options`: PlannerConfig fields beyond `weights` (the search's time budget); `ambiguity`:
    the policy without a person (None: the template's); with the person, the robot asks."""
    from inteliplan.evaluation.tasks import load_tasks

    template = load_template(template_name)
    ambiguity = ambiguity or template.ambiguity
    tasks = load_tasks(tasks_file, template)
    results: dict[str, list[TaskScore]] = {}
    wall: dict[str, float] = {}
    adapters: dict[str, str] = {}
    shared = PlannerConfig(weights=weights, **(options or {}))
    crashes: list[str] = []
    for system in systems:
        started = time.perf_counter()
        cfg = replace(shared, constrained=system == "ours")
        planner = Planner.load(template, base, None if system == "prompt" else (adapter or "default"), cfg)
        adapters[system] = _adapter_info(planner)
        bar = tqdm(tasks, desc=f"tasks {system}", unit="task", file=sys.stderr)
        rows = []
        for task in bar:
            rows.append(_scored(planner, task, world, ambiguity, crashes))
            bar.set_postfix(plan=f"{rate_tasks(rows, 'solo_plan_ok'):.0f}%")
        results[system] = rows
        wall[system] = time.perf_counter() - started
    out.mkdir(parents=True, exist_ok=True)
    mark_eval_folder(out)
    if crashes:
        (out / "errors.txt").write_text("\n".join(crashes))
    summary = summarize_tasks(results, ambiguity)
    (out / "tasks_report.md").write_text(tasks_markdown(tasks_file, template_name, command, world, weights,
                                                        summary, results, wall))
    (out / "tasks_summary.json").write_text(json.dumps(
        {"command": command, "weights": weights, "ambiguity": ambiguity, "search_seconds": shared.search_seconds,
         "world": world, "adapters": adapters, "wall_s": wall, "summary": summary,
         "results": {s: [r.__dict__ for r in rows] for s, rows in results.items()}}, indent=2))
    return summary


