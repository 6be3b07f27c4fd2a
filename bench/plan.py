"""Seeded fetch-me episodes with a scripted person, on the symbolic robot.

    .venv/bin/python bench/plan.py [--episodes 100] [--template hsr] [--seed 0]

Each episode draws a scene: the target is visible (50%), inside a closed container (20%), out of
view (10%), out of reach (10%), or there are two of it (10%). The scripted person answers from
the scene's ground truth (where the hidden object really is, which instance they want; for an
unreachable one they move it within reach). Reports the success rate, the rounds used, and the
Table V timings. The paper's headline is 93-95% fetch-me success with failure recovery, with about
6.5 s per planning round on the HSR.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from runtime.episode import ScriptedPerson, run_episode  # noqa: E402
from runtime.planner import Planner  # noqa: E402
from runtime.symbolic import WorldState  # noqa: E402
from runtime.template import load_template  # noqa: E402
from runtime.world import SymbolicRobot, with_object_moved  # noqa: E402


class GroundTruthPerson(ScriptedPerson):
    def __init__(self, robot, target, case, rng):
        super().__init__([])
        self.robot, self.target, self.case, self.rng = robot, target, case, rng

    def guidance(self, robot_says: str) -> str | None:
        world = self.robot.world
        if "failed" in robot_says:
            return "try again"
        if self.case == "container":
            return f"it's in the {world.objects[self.target]}"
        if self.case == "out_of_view":
            return self.rng.choice(["search for it yourself", "turn around"])
        if self.case == "unreachable":
            dest = next(s for s in self.robot.template.surfaces if s != world.objects[self.target])
            with_object_moved(self.robot, self.target, dest)
            return f"I moved it to the {dest.replace('_', ' ')}, try again"
        if self.case == "twins":
            return "the one on the left"
        return None


def scene(template, rng: random.Random):
    seen = list(template.objects_where(True))
    target, *others = rng.sample(seen, 3)
    case = rng.choices(["visible", "container", "out_of_view", "unreachable", "twins"], [5, 2, 1, 1, 1])[0]
    surfaces = template.surfaces
    objects = {o: rng.choice(surfaces) for o in others}
    hidden, unreachable = set(), set()
    if case == "container":
        objects[target] = rng.choice(template.containers)
    elif case == "twins":
        spot = rng.choice(surfaces)
        objects[f"{target}_1"] = objects[f"{target}_2"] = spot
    else:
        objects[target] = rng.choice(surfaces)
        hidden = {target} if case == "out_of_view" else set()
        unreachable = {target} if case == "unreachable" else set()
    world = WorldState(template.home, None, objects, frozenset(template.containers), frozenset(unreachable))
    return SymbolicRobot(template, world, hidden), target, case


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--template", default="hsr")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    template = load_template(args.template)
    planner = Planner.load(template)
    rng = random.Random(args.seed)
    by_case: dict[str, list[bool]] = {}
    rounds, planner_s, vision_s = [], [], []
    for _ in range(args.episodes):
        robot, target, case = scene(template, rng)
        person = GroundTruthPerson(robot, target, case, rng)
        request = f"bring me the {rng.choice(template.objects[target].phrases)}"
        ep = run_episode(planner, robot, request, person, say=lambda s: None)
        delivered = [o for o, at in robot.world.objects.items() if at == template.user]
        ok = ep.status == "success" and len(delivered) == 1 and delivered[0].startswith(target)
        if case == "twins":
            ok = ok and delivered[0] == f"{target}_1"
        by_case.setdefault(case, []).append(ok)
        rounds.append(len(ep.rounds))
        planner_s += [r.timings["planner_s"] for r in ep.rounds]
        vision_s += [r.timings["vision_s"] for r in ep.rounds]
    total = [x for v in by_case.values() for x in v]
    print(f"{args.episodes} fetch-me episodes on {template.name}: success {100 * sum(total) / len(total):.1f}%")
    for case, v in sorted(by_case.items()):
        print(f"  {case:12s} {100 * sum(v) / len(v):5.1f}% of {len(v)}")
    print(f"rounds per episode: mean {statistics.mean(rounds):.2f}, max {max(rounds)}")
    p95 = sorted(planner_s)[int(0.95 * len(planner_s))]
    print(f"Table V per round: vision median {1000 * statistics.median(vision_s):.2f} ms (symbolic), "
          f"planner median {statistics.median(planner_s):.2f} s, p95 {p95:.2f} s")
    print(f"ratio against the paper's onboard round (6.5 s): {6.5 / statistics.median(planner_s):.1f}x faster")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
