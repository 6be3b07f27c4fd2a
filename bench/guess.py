"""Words the lists lack: how the reader alone, and the reader with a guess, read task files.

For each task of the files: the mentions the reader (the template's lists) finds, and, where it
finds none, the guess of each candidate ranker, and whether the guess fits the task's goal (an
object of the guessed kind, or the guessed object, is one the goal wants moved). The rankers,
measured in one run:
- `minilm`: all-MiniLM-L6-v2 over the template's phrases (runtime/similarity.py, `--guess minilm`);
- `llm`: the planner's own base model (SmolLM2-135M-Instruct), each candidate's phrase scored by
  its mean token log-probability after the request.
Both guess only where the best candidate is sure (GuessConfig's threshold for minilm; a margin in
mean log-probability for llm); an unsure guess is no guess, and the robot asks as before.

Cost: the reader's ms per request, and each ranker's, p50 / p99 / max, with the ranker's ratio to
the reader measured in the same run.

    .venv/bin/python bench/guess.py [--tasks FILE ...] [--template kitchen] [--no-llm]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

from inteliplan.runtime.contract.request import read
from inteliplan.runtime.similarity import Guesser, SentenceEncoder, candidate_phrases, may_guess
from inteliplan.runtime.template import Template, load_template

FILES = ("examples/unlisted_words_dev.jsonl", "examples/saycan_families_dev.jsonl", "bench/stress_tasks.jsonl")


def goal_objects(goal: dict) -> set[str]:
    if "any_of" in goal:
        return set().union(*(goal_objects(g) for g in goal["any_of"]))
    out = {o for o, _ in goal.get("at", [])}
    return out | ({goal["holding"]} if goal.get("holding") else set())


def fits(name: str, is_kind: bool, wanted: set[str], template: Template) -> bool:
    if not is_kind:
        return name in wanted
    return any(template.objects[o].is_a(name) for o in wanted if o in template.objects)


class LLMRanker:
    """Each candidate's first phrase scored by the base model after the request."""

    def __init__(self, template: Template, margin: float):
        from inteliplan.runtime.llm.loading import load_model

        self.lm, self.margin = load_model(None), margin
        self.candidates = [(n, k, phrases[0]) for n, k, phrases in candidate_phrases(template)]

    @torch.inference_mode()
    def scores(self, text: str) -> list[tuple[float, str, bool]]:
        tok = self.lm.tokenizer
        prefix = tok.encode(f'A person in a kitchen says: "{text}". What they want is')
        rows = [tok.encode(" " + phrase) for _, _, phrase in self.candidates]
        width = len(prefix) + max(map(len, rows))
        ids = torch.zeros(len(rows), width, dtype=torch.long)
        for i, r in enumerate(rows):
            ids[i, :len(prefix) + len(r)] = torch.tensor(prefix + r)
        logp = torch.log_softmax(self.lm.model(ids).float(), -1)
        out = []
        for i, ((name, is_kind, _), r) in enumerate(zip(self.candidates, rows, strict=True)):
            pos = torch.arange(len(prefix) - 1, len(prefix) - 1 + len(r))
            out.append((logp[i, pos, torch.tensor(r)].mean().item(), name, is_kind))
        return sorted(out, reverse=True)

    def guess(self, text: str):
        ranked = self.scores(text)
        return ranked[0] if ranked[0][0] - ranked[1][0] >= self.margin else None


def percentiles(ms: list[float]) -> str:
    q = sorted(ms)
    return (f"p50 {statistics.median(q):.2f} ms, p99 {q[min(len(q) - 1, int(0.99 * len(q)))]:.2f} ms, "
            f"max {q[-1]:.2f} ms")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(FILES))
    p.add_argument("--template", default="kitchen")
    p.add_argument("--no-llm", action="store_true", help="the MiniLM ranker alone")
    p.add_argument("--llm-margin", type=float, default=0.5)
    p.add_argument("--show", action="store_true", help="each request's two best MiniLM candidates")
    args = p.parse_args()
    torch.set_num_threads(2)
    template = load_template(args.template)
    rankers = {"minilm": Guesser(template, SentenceEncoder())}
    if not args.no_llm:
        rankers["llm"] = LLMRanker(template, args.llm_margin)
    cost: dict[str, list[float]] = {"reader": [], **{n: [] for n in rankers}}
    for path in args.tasks:
        tasks = [json.loads(line) for line in Path(path).read_text(encoding="utf-8").splitlines() if line.strip()]
        counts = {n: [0, 0] for n in rankers}  # guessed, guessed and fitting
        unread = 0
        for task in tasks:
            text, wanted = task["instruction"], goal_objects(task["goal"])
            t0 = time.perf_counter()
            request = read(text, template)  # each text once: the memo holds nothing of it yet
            _ = request.mentions, request.places, request.parts
            cost["reader"].append((time.perf_counter() - t0) * 1000)
            holding = task["start"]["robot"].get("holding")
            if not may_guess(request, holding):
                continue
            unread += 1
            line = [f"  {task['id']:12s} {text!r}"]
            for name, ranker in rankers.items():
                t0 = time.perf_counter()
                # as the runtime asks it: never what the request rules out
                guess = ranker.guess(text, request.excluded) if name == "minilm" else ranker.guess(text)
                cost[name].append((time.perf_counter() - t0) * 1000)
                if name == "minilm" and args.show:
                    top = ranker.scores(text)[:2]
                    line.append("top " + ", ".join(f"{n} {sc:.3f}" for sc, n, _ in top))
                if guess is None:
                    line.append(f"{name}: none")
                    continue
                g_name, g_kind = (guess.name, guess.is_kind) if name == "minilm" else guess[1:]
                ok = fits(g_name, g_kind, wanted, template)
                counts[name][0] += 1
                counts[name][1] += ok
                line.append(f"{name}: {g_name} ({'fits' if ok else 'wrong'})")
            print("; ".join(line))
        print(f"{path}: {len(tasks)} tasks, {unread} to guess for; "
              + "; ".join(f"{n}: {g} guessed, {f} fit the goal" for n, (g, f) in counts.items()))
    reader = cost["reader"]
    print(f"reader: {percentiles(reader)} ({len(reader)} requests)")
    for name in rankers:
        if cost[name]:
            ratio = statistics.median(cost[name]) / statistics.median(reader)
            print(f"{name}: {percentiles(cost[name])} ({len(cost[name])} requests), "
                  f"{ratio:.2f}x the reader's p50")
    return 0


if __name__ == "__main__":
    sys.exit(main())
