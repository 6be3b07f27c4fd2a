"""Seeded fetch-me episodes with a scripted person, in MuJoCo (or on the symbolic robot).

    .venv/bin/python bench/plan.py [--episodes 100] [--template hsr] [--seed 0] [--world mujoco|symbolic]

Each episode draws a scene: the target is visible (50%), inside a closed container (20%), out of
view (10%), out of reach (10%), or there are two of it (10%). The scripted person answers from
the scene's ground truth (where the hidden object really is, which instance they want; for an
unreachable one they move it within reach). In MuJoCo the cases are physical: a closed container,
a screen that blocks the camera, the back of the high shelf, two instances left and right.
Reports the success rate, the rounds used, and the Table V timings, and lists the failed
episodes. The paper's headline is 93-95% fetch-me success with failure recovery, with about
6.5 s per planning round on the HSR.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.inputs import exit_code  # noqa: E402
from inteliplan.runtime.threads import quiet_openmp  # noqa: E402

quiet_openmp()  # before torch loads, as `inteliplan` does

from inteliplan.evaluation.reports import percentiles  # noqa: E402
from inteliplan.runtime.episode import run_episode  # noqa: E402
from inteliplan.runtime.errors import DataError  # noqa: E402
from inteliplan.runtime.persons import ScriptedPerson  # noqa: E402
from inteliplan.runtime.planner import WEIGHTS, Planner, PlannerConfig  # noqa: E402
from inteliplan.runtime.sim.dataset import LeRobotRecorder  # noqa: E402
from inteliplan.runtime.sim.layout import load_layout  # noqa: E402
from inteliplan.runtime.sim.scene_setup import object_fits  # noqa: E402
from inteliplan.runtime.template import load_template  # noqa: E402

# Surfaces whose front is seen at an angle from the start pose, so that a screen on the line of
# sight does not stand in the arm's way (measured: scene setup finds no such spot on the others).
HIDEABLE = {"hsr": ("dining_table", "living_table")}
from inteliplan.runtime.symbolic_robot import load_robot, with_object_moved  # noqa: E402


def where(robot, obj: str) -> str | None:
    """Where an object really is: the symbolic state, or the physics."""
    return robot.where(obj)


class GroundTruthPerson(ScriptedPerson):
    def __init__(self, robot, target, case, rng, start_at):
        super().__init__([])
        self.robot, self.target, self.case, self.rng, self.start_at = robot, target, case, rng, start_at

    def guidance(self, robot_says: str) -> str | None:
        if "failed" in robot_says:
            return "try again"
        if self.case == "container":
            return f"it's in the {self.start_at}"
        if self.case == "out_of_view":
            return f"it's on the {self.start_at.replace('_', ' ')}, have a look there"
        if self.case == "unreachable":
            dest = next(s for s in self.robot.template.surfaces if s not in (self.start_at, "shelf"))
            with_object_moved(self.robot, self.target, dest)
            return f"I moved it to the {dest.replace('_', ' ')}, try again"
        if self.case == "twins":
            return "the one on the left"
        if self.case == "search_far":
            return self.rng.choice(("search for it yourself", "look for it", "go ahead and find it"))
        return None


def scene(template, rng: random.Random) -> tuple[dict, str, str, str]:
    seen = list(template.objects_where(True))
    target, *others = rng.sample(seen, 3)
    case = rng.choices(["visible", "container", "out_of_view", "unreachable", "twins", "search_far"],
                       [5, 2, 1, 1, 1, 2])[0]
    surfaces = list(template.surfaces)
    high = max(surfaces, key=lambda s: template.locations[s].height or 0)
    objects = [{"name": o, "at": rng.choice(surfaces)} for o in others]
    layout = load_layout(template.folder, tuple(template.locations))
    fitting = [c for c in template.containers if object_fits(template, layout, target, c)]
    if case == "container" and not fitting:
        case = "visible"
    at = rng.choice(fitting) if case == "container" else rng.choice(surfaces)
    if case == "unreachable":
        at = high
    if case in ("out_of_view", "search_far"):  # behind a screen: where one can hide it, the approach free
        at = rng.choice([s for s in surfaces if s in HIDEABLE.get(template.name, surfaces)])
    hidden = case in ("out_of_view", "search_far")  # search_far: the person says only "search"
    first = {"name": target, "at": at, "hidden": hidden, "unreachable": case == "unreachable"}
    objects.append(first)
    if case == "twins":
        first["name"] = f"{target}_1"  # instances are named as in the training data
        objects.append({"name": f"{target}_2", "at": at})
    return {"robot": {"at": template.home, "holding": None}, "objects": objects, "open": []}, target, case, at


def describe(ep) -> str:
    def results(r):
        return [x["action"] + ("" if x["ok"] else " FAILED " + x["reason"]) for x in r.results]

    return " | ".join(f"r{r.index}: [{r.prompt_fields['vision']}] {r.raw_reply} {results(r)}" for r in ep.rounds)


def left_twin(robot, target: str) -> str:
    (sighting,), _ = robot.observe(((target, False),))
    left = next((i.name for i in sighting.instances if i.side == "left"), target)
    return robot.scene_name(left)  # perception's name -> the scene's


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--template", default="hsr")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--world", choices=("mujoco", "symbolic"), default="mujoco")
    p.add_argument("--plot", type=Path, default=None, help="write a success-by-case bar chart (PNG) here")
    p.add_argument("--weights", choices=WEIGHTS, default="auto")
    p.add_argument("--lerobot", type=Path, default=None, metavar="DIR",
                   help="record every executed plan as a LeRobotDataset here (MuJoCo); each episode is also "
                        "run once without recording, for the overhead")
    return p.parse_args()


@dataclass
class Tally:
    """What the episodes gave: success by case, rounds, per-round timings, wall times, searches."""

    by_case: dict[str, list[bool]] = field(default_factory=dict)
    rounds: list[int] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    times: dict[str, list[float]] = field(default_factory=lambda: {
        k: [] for k in ("vision_s", "feasibility_s", "planner_s", "execution_s", "round_s")})
    walls: dict[str, list[float]] = field(default_factory=dict)  # episode wall time by case
    searches: list[dict] = field(default_factory=list)  # each search's result: places looked, simulated time

    def add(self, ep, case: str, ok: bool, wall_s: float) -> None:
        self.by_case.setdefault(case, []).append(ok)
        self.walls.setdefault(case, []).append(wall_s)
        self.searches += [x for r in ep.rounds for x in r.results if x["action"].startswith("search(")]
        self.rounds.append(len(ep.rounds))
        for r in ep.rounds:
            for k in self.times:
                if k in r.timings:
                    self.times[k].append(r.timings[k])
            self.times["round_s"].append(r.timings["vision_s"] + r.timings["feasibility_s"] + r.timings["planner_s"])

    def print_walls_and_searches(self) -> None:
        print("episode wall time by case (median / max s): " + ", ".join(
            f"{c} {statistics.median(v):.1f} / {max(v):.1f}" for c, v in sorted(self.walls.items())))
        sims = [x["sim_s"] for x in self.searches if "sim_s" in x]
        if sims:
            print(f"search: {len(sims)} runs, simulated time median {statistics.median(sims):.1f} s, "
                  f"max {max(sims):.1f} s; places looked at most {max(x.get('places', 0) for x in self.searches)}")


def draw(args, template, rng: random.Random, tmp: Path, i: int):
    """A seeded scene and its robot; a draw that cannot be set up physically (nowhere to hide the
    object) is redrawn. Returns (robot, scene, target, case, where the target is)."""
    while True:
        raw, target, case, at = scene(template, rng)
        (tmp / "scene.json").write_text(json.dumps(raw))
        try:
            return load_robot(args.world, tmp / "scene.json", template, args.seed + i), raw, target, case, at
        except DataError as e:
            print(f"redrawn: {e}", file=sys.stderr)


def episode(template, planner, robot, raw, target, case, at, rng, recorder=None):
    """One fetch-me episode: (episode, success, wall s, request, wanted)."""
    wanted = left_twin(robot, target) if case == "twins" else target
    person = GroundTruthPerson(robot, target, case, rng, at)
    request = f"bring me the {rng.choice(template.objects[target].phrases)}"
    started = time.perf_counter()
    ep = run_episode(planner, robot, request, person, say=lambda s: None, recorder=recorder)
    wall_s = time.perf_counter() - started
    delivered = [o["name"] for o in raw["objects"] if where(robot, o["name"]) == template.user]
    return ep, ep.status == "success" and delivered == [wanted], wall_s, request, (delivered, wanted)


def main() -> int:
    args = parse_args()
    if args.lerobot and args.world != "mujoco":
        raise SystemExit("bench/plan.py: --lerobot records the MuJoCo world: use --world mujoco")
    template = load_template(args.template)
    planner = Planner.load(template, cfg=PlannerConfig(weights=args.weights))
    rng, tally, tmp = random.Random(args.seed), Tally(), Path(tempfile.mkdtemp())
    recorder, plain_walls, recorded_walls = None, [], []
    try:
        for i in tqdm(range(args.episodes), desc="episodes"):
            robot, raw, target, case, at = draw(args, template, rng, tmp, i)
            if args.lerobot:  # the same episode without recording first: the overhead, paired
                state = rng.getstate()
                plain_walls.append(episode(template, planner, robot, raw, target, case, at, rng)[2])
                robot.close()
                rng.setstate(state)
                robot = load_robot(args.world, tmp / "scene.json", template, args.seed + i)
                recorder = recorder or LeRobotRecorder(args.lerobot, robot.spec)
                recorder.context = {"episode": i, "case": case}  # the recorder adds scene and seed
            ep, ok, wall_s, request, (delivered, wanted) = episode(
                template, planner, robot, raw, target, case, at, rng, recorder)
            tally.add(ep, case, ok, wall_s)
            recorded_walls.append(wall_s)
            if not ok:
                (tmp / f"failed_{i}.json").write_text(json.dumps(raw))  # to replay: plan --scene FILE
                tally.failures.append(f"[{case}] {request!r} -> {ep.status}; got {delivered}, wanted {wanted}; "
                                      f"{describe(ep)}")
            robot.close()
    finally:  # Ctrl-C included: what was recorded stays readable
        if recorder is not None:
            recorder.close()
    report(args, template, tally.by_case, tally.rounds, tally.times)
    tally.print_walls_and_searches()
    if recorder is not None:
        report_recording(recorder, plain_walls, recorded_walls)
    if args.plot:
        plot(tally.by_case, args.plot, f"fetch-me success on {template.name} ({args.world}), {args.episodes} episodes")
    print(f"failed episodes (scenes in {tmp}):" if tally.failures else "no failed episodes", *tally.failures,
          sep="\n  ")
    return 0


def report_recording(recorder, plain: list[float], recorded: list[float]) -> None:
    """Each episode ran without recording, then with it: the wall times side by side."""
    size = sum(f.stat().st_size for f in recorder.root.rglob("*") if f.is_file())
    frames = recorder.dataset.meta.total_frames
    p, r = percentiles(plain), percentiles(recorded)
    print(f"lerobot: {recorder.episodes} episodes ({len(recorded)} fetch episodes), {frames} frames "
          f"in {recorder.root}, "
          f"{size / 1e6:.1f} MB ({size / 1e6 / max(1, recorder.episodes):.2f} MB per episode, "
          f"{size / 1e3 / max(1, frames):.1f} kB per frame)")
    print(f"fetch-episode wall time without / with recording: p50 {p['p50']:.2f} / {r['p50']:.2f} s, "
          f"p99 {p['p99']:.2f} / {r['p99']:.2f} s, max {p['max']:.2f} / {r['max']:.2f} s; "
          f"ratio of the totals {sum(recorded) / sum(plain):.2f}x; rendering and adding frames "
          f"{recorder.render_s / max(1, frames) * 1000:.1f} ms per frame")
    print(f"open it: inteliplan episodes {recorder.root}")


def plot(by_case: dict[str, list[bool]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted(by_case)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.bar(cases, [100 * sum(by_case[c]) / len(by_case[c]) for c in cases], color="#4c72b0")
    ax.axhspan(93, 95, color="#dd8452", alpha=0.3, label="paper: 93-95%")
    for i, c in enumerate(cases):
        ax.text(i, 2, f"n={len(by_case[c])}", ha="center", color="white")
    ax.set_ylim(0, 105)
    ax.set_ylabel("success (%)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"plot: {path}")


def report(args, template, by_case, rounds, times) -> None:
    total = [x for v in by_case.values() for x in v]
    print(
        f"{args.episodes} fetch-me episodes on {template.name} ({args.world}): "
        f"success {100 * sum(total) / len(total):.1f}% (paper: 93-95%)"
    )
    for case, v in sorted(by_case.items()):
        print(f"  {case:12s} {100 * sum(v) / len(v):5.1f}% of {len(v)}")
    print(f"rounds per episode: mean {statistics.mean(rounds):.2f}, max {max(rounds)}")
    med = {k: statistics.median(v) for k, v in times.items() if v}
    print("Table V per round (median): " + ", ".join(f"{k[:-2]} {v * 1000:.1f} ms" for k, v in med.items()))
    print(
        f"planning round (vision + feasibility + planner) median {med['round_s']:.2f} s (target 0.6 s); "
        f"feasibility median {med['feasibility_s'] * 1000:.1f} ms (target 20 ms)"
    )
    q = percentiles(times["planner_s"])
    print(f"planner per query: p50 {q['p50']:.2f} s, p90 {q['p90']:.2f} s, p99 {q['p99']:.2f} s, "
          f"max {q['max']:.2f} s ({q['n']} queries)")
    print(f"ratio against the paper's onboard round (6.5 s): {6.5 / med['round_s']:.1f}x faster")


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/plan.py"))
