"""The eval reports: summaries, Markdown tables (the paper's Tables II, IV and V, Figs. 4
and 5) and the files an eval folder holds."""

from __future__ import annotations

import csv
import json
import math
import statistics
from collections import defaultdict
from pathlib import Path

from inteliplan.evaluation.plots import plot_categories
from inteliplan.evaluation.scoring import ERROR, SPLITS, Scored, TaskScore, rate, rate_tasks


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


ANCHORS = ("Anchors (SayCan's 101 instructions, without a person): InteLiPlan paper (Mistral 7B) plan 83 / "
           "execute 82; SayCan (PaLM 540B) 84 / 74.")


WAYS = (("without a person", "solo_plan_ok", "solo_execute_ok"), ("with a person", "plan_ok", "execute_ok"))


def percentiles(values: list[float]) -> dict:
    """p50 / p90 / p99 / max (nearest rank), the figures a latency report needs."""
    v = sorted(values)

    def rank(q):
        return v[min(len(v) - 1, max(0, math.ceil(q * len(v)) - 1))]

    return {"p50": rank(0.5), "p90": rank(0.9), "p99": rank(0.99), "max": v[-1], "n": len(v)} if v else {}


def summarize_tasks(results: dict[str, list[TaskScore]], ambiguity: str = "ask") -> dict:
    """`ambiguity`: the policy the tasks ran under without a person (with one: ask)."""
    summary = {}
    for system, rows in results.items():
        families = list(dict.fromkeys(r.family for r in rows))
        groups = {f: [r for r in rows if r.family == f] for f in families} | {"all": rows}
        summary[system] = {
            "plan": rate_tasks(rows, "solo_plan_ok"), "execute": rate_tasks(rows, "solo_execute_ok"),
            "plan_with_person": rate_tasks(rows, "plan_ok"), "execute_with_person": rate_tasks(rows, "execute_ok"),
            "n": len(rows), "ambiguity": {"solo": ambiguity, "person": "ask"},
            "by_family": {f: {key: rate_tasks(g, key) for _, p, e in WAYS for key in (p, e)} | {"n": len(g)}
                          for f, g in groups.items()},
            "planner_query_s": percentiles([q for r in rows for q in r.queries_s]),
            "false_success": false_success(rows),
            "errors": [r.id for r in rows if r.status.startswith(ERROR)],
        }
    return summary


def false_success(rows: list[TaskScore]) -> list[str]:
    """The tasks whose episode reported `success` though its goal failed: a status that does not
    tell the truth. Every report should list none."""
    return [r.id for r in rows if r.status == "success" and not r.execute_ok
            or r.solo_status == "success" and not r.solo_execute_ok]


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
             "task's scripted guidance answers and the last plan is scored.  ",
             f"Ambiguity policy: without a person `{next(iter(summary.values()))['ambiguity']['solo']}`, "
             "with a person `ask` (runtime/choice.py).", "",
             "| family | tasks | " + " | ".join(f"{s} {w} plan | {s} {w} execute" for s in systems
                                               for w, _, _ in WAYS) + " |",
             "|---|---:|" + "---:|" * (4 * len(systems))]
    families = list(next(iter(summary.values()))["by_family"])
    for f in families:
        cells = [f"{summary[s]['by_family'][f][k]:.0f}" for s in systems for _, p, e in WAYS for k in (p, e)]
        name = f"**{f}**" if f == "all" else f
        lines.append(f"| {name} | {summary[systems[0]]['by_family'][f]['n']} | " + " | ".join(cells) + " |")
    lines += ["", "Tasks whose status is `success` but whose goal failed (must be none): " + "; ".join(
        f"{s} {len(v['false_success'])}" + (f" ({', '.join(v['false_success'])})" if v["false_success"] else "")
        for s, v in summary.items())]
    for s, v in summary.items():
        if v.get("errors"):
            lines += ["", f"Tasks that raised an error (tracebacks in errors.txt): {s} {len(v['errors'])} "
                          f"({', '.join(v['errors'])})"]
    lines += ["", ANCHORS, "", "## Planner time per query (s)", "",
              "| system | queries | p50 | p90 | p99 | max |", "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {s} | {t['n']} | {t['p50']:.2f} | {t['p90']:.2f} | {t['p99']:.2f} | {t['max']:.2f} |"
              for s, v in summary.items() if (t := v["planner_query_s"])]
    for s, rows in results.items():
        bad = [r for r in rows if not (r.solo_plan_ok and r.solo_execute_ok and r.plan_ok and r.execute_ok)]
        lines += ["", f"## Failing tasks: {s} ({len(bad)} of {len(rows)} fail one way or the other)", ""]
        lines += [f"- `{r.id}` ({r.family}) {r.instruction!r}: {r.status}; replies {r.replies}; "
                  f"without a person: {'ok' if r.solo_plan_ok and r.solo_execute_ok else r.solo_why}"
                  + (f" ({r.solo_status}; replies {r.solo_replies})" if r.solo_status else "") + "; "
                  f"with a person: {'ok' if r.plan_ok and r.execute_ok else r.why}" for r in bad]
    return "\n".join(lines) + "\n"
