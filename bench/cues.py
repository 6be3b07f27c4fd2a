"""What each cue list of the language file is worth: the real-request dev benchmark with the full
language beside the same planner with one list left out, in one run.

    .venv/bin/python bench/cues.py [--tasks examples/saycan_families_dev.jsonl] [--lists delivery ...]

The cue lists of `robot_templates/lang/en.json` drive rules: where the person may be a
destination (`delivery`), where a plan may not end holding (`delivery_verbs`), the bin
(`disposal`), a side or a source place that chooses a candidate (`sides`, `source_before`), a
count or "all" that chooses every instance (`all_of` with `counts`), "any of them" (`any_choice`),
what a request rules out (`negation`), stop words (`stop`). Each list is emptied in turn (a word
no text holds), task by task beside the full language, on the symbolic kitchen. The search's time
budget is off, so each config does the same work whatever the machine's load. Prints plan %
without and with a person, the change against the full language, and the planner time per query
(p50 / p99 / max) of each config. Tune on the dev file only: the benchmark itself is reported, not
tuned on.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.inputs import exit_code  # noqa: E402

LISTS = {"delivery": ("delivery",), "delivery_verbs": ("delivery_verbs",), "disposal": ("disposal",),
         "sides": ("sides",), "source_before": ("source_before",), "counts and all": ("all_of", "counts"),
         "any_choice": ("any_choice",), "negation": ("negation",), "stop": ("stop",)}
NEVER = "\x00"  # check_user_text refuses control characters, so no request holds it


def without(template, keys: tuple[str, ...]):
    """The template with the given lists of its language emptied."""
    from inteliplan.runtime.language import Language

    lang = template.lang
    words = {k: (NEVER,) if k in keys else v for k, v in lang.words.items()}
    counts = {} if "counts" in keys else dict(lang.counts)
    return dataclasses.replace(template, lang=Language(lang.code, words, counts))


def run(planner, tasks, templates: dict) -> dict[str, list]:
    """Each task under each language in turn, so that the machine's state falls on all alike."""
    from tqdm import tqdm

    from inteliplan.evaluation.scoring import score_task

    results: dict[str, list] = {name: [] for name in templates}
    for task in tqdm(tasks, desc="tasks", unit="task", file=sys.stderr):
        for name, template in templates.items():
            planner.template = template
            results[name].append(score_task(planner, task, "symbolic"))
    return results


def row(name: str, scores: list, full: list | None) -> str:
    from inteliplan.evaluation.reports import percentiles

    q = percentiles([x for s in scores for x in s.queries_s])
    solo = 100 * sum(s.solo_plan_ok for s in scores) / len(scores)
    person = 100 * sum(s.plan_ok for s in scores) / len(scores)
    if full is None:
        change = "- | -"
    else:
        d_solo = solo - 100 * sum(s.solo_plan_ok for s in full) / len(full)
        d_person = person - 100 * sum(s.plan_ok for s in full) / len(full)
        changed = [s.id for s, f in zip(scores, full, strict=True)
                   if (s.solo_plan_ok, s.plan_ok) != (f.solo_plan_ok, f.plan_ok)]
        change = f"{d_solo:+.1f} / {d_person:+.1f} | {', '.join(changed) or '-'}"
    return f"| {name} | {solo:.1f} / {person:.1f} | {change} | {q['p50']:.2f} / {q['p99']:.2f} / {q['max']:.2f} |"


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", type=Path, default=ROOT / "examples" / "saycan_families_dev.jsonl")
    p.add_argument("--lists", nargs="+", choices=sorted(LISTS), default=sorted(LISTS))
    p.add_argument("--adapter", default=None, help="adapter folder (default: the shipped one)")
    return p.parse_args()


def main() -> int:
    args = parse_args()
    from inteliplan.evaluation.tasks import load_tasks
    from inteliplan.runtime.planner import Planner, PlannerConfig
    from inteliplan.runtime.template import load_template

    template = load_template("kitchen")
    tasks = load_tasks(args.tasks, template)
    planner = Planner.load(template, None, args.adapter or "default", PlannerConfig(search_seconds=None))
    templates = {"full language": template} | {f"without {k}": without(template, LISTS[k]) for k in args.lists}
    results = run(planner, tasks, templates)
    full = results["full language"]
    print(f"{args.tasks.name}: {len(tasks)} tasks, kitchen, symbolic world, no time budget")
    print("| language | plan % without / with a person | change against the full language | "
          "tasks that changed | planner p50 / p99 / max (s) |")
    print("|---|---:|---:|---|---:|")
    for name, scores in results.items():
        print(row(name, scores, None if name == "full language" else full))
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/cues.py"))
