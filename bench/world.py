"""The simulated world's speed: render+detect, feasibility, and skills against simulated time.

    .venv/bin/python bench/world.py [--scenes 6] [--template hsr]

Peers measured in the same run:
- render+detect: the same head-camera frame at MuJoCo's default visual quality (shadows and 4x
  multisampling on) against ours (off);
- head scan: ours renders a view while the head moves on to the next, against reading each
  frame before the head moves (the same objects must be found);
- feasibility: the same placo solve started from a fixed neutral posture at the location's stand
  pose (no analytic seed, no quick geometric rejection) against ours, on the same queries (the
  objects seen from the dock, plus probes at the back and the middle of every surface); the issue's budget is a
  median of 20 ms and a p95 of 50 ms (the paper's reachability graph takes 5 s);
- skills: simulated seconds per wall-clock second (the real-time factor; the peer is the clock).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.inputs import exit_code  # noqa: E402

os.environ.setdefault("MUJOCO_GL", "egl")

from inteliplan.runtime import contract as C  # noqa: E402
from inteliplan.runtime.sim.mujoco_robot import MujocoRobot, load_mujoco_scene  # noqa: E402
from inteliplan.runtime.sim.scene_setup import generate_scene  # noqa: E402
from inteliplan.runtime.sim.sim import Sim  # noqa: E402
from inteliplan.runtime.sim.vision import Detection, capture  # noqa: E402
from inteliplan.runtime.template import load_template  # noqa: E402


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q * (len(xs) - 1)))]


def ms(xs):
    return f"median {statistics.median(xs) * 1000:6.1f} ms, p95 {pct(xs, 0.95) * 1000:6.1f} ms (n={len(xs)})"


def render_detect(robot: MujocoRobot, sim: Sim, n: int = 10) -> list[float]:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        robot.detector.detect(capture(sim, rgb=True))
        out.append(time.perf_counter() - t)
    return out


def scans(robot: MujocoRobot, n: int = 3) -> tuple[list[float], list[float]]:
    """The head scan: pipelined (ours) against reading each frame before the head moves on."""
    ours, peer = [], []
    for _ in range(n):
        seen = {}
        for pipelined, out in ((True, ours), (False, peer)):
            t = time.perf_counter()
            seen[pipelined] = robot.look(pipelined=pipelined)
            out.append(time.perf_counter() - t)
        # The physics runs on between the two scans, so poses differ in the last digits; from the
        # same state the two give equal detections (tests/runtime/sim/test_vision_and_reach.py).
        if set(seen[True]) != set(seen[False]):
            raise AssertionError("the pipelined scan found other objects than the frame-by-frame one")
    return ours, peer


def unseeded(robot: MujocoRobot):
    """The peer: start every solve from the reach posture at the stand pose."""
    reach = robot.reach

    def seed(p, yaw, posture, _orig=reach._seed):
        q, T = _orig(p, yaw, posture)
        piece = min(robot.layout.furniture.values(), key=lambda f: (f.stand_pose()[0] - p[0]) ** 2 +
                    (f.stand_pose()[1] - p[1]) ** 2)
        x, y, yaw0 = piece.stand_pose()
        return reach.posture | dict(zip(robot.spec.base_joints, (x, y, yaw0), strict=True)), T

    return seed


def probes(robot: MujocoRobot) -> list[Detection]:
    """Targets 4 cm above the back strip and the middle of every surface: far and near queries."""
    out = []
    for name in robot.template.surfaces:
        piece = robot.layout.furniture[name]
        (cx, cy), (hx, _) = piece.region.center, piece.region.half
        for lx in (cx - hx + 0.02, cx):
            p = piece.to_world((lx, cy, piece.region.z + 0.04))
            out.append(Detection("probe", f"probe_{name}", p, (0, 0, 1, 1), 1, 1.0))
    return out


def feasibility(robot: MujocoRobot) -> tuple[dict[bool, list[float]], dict[bool, list[float]]]:
    """Ours and the peer on the same detections, grouped by our answer."""
    ours: dict[bool, list[float]] = {True: [], False: []}
    peer: dict[bool, list[float]] = {True: [], False: []}
    seen = list(robot.look().values()) + probes(robot)
    reach = robot.reach
    seed, reject = reach._seed, reach._quick_reject
    for d in seen:
        t = time.perf_counter()
        ok = robot.can_pick(d).ok
        ours[ok].append(time.perf_counter() - t)
        reach._seed, reach._quick_reject = unseeded(robot), lambda *a: ""
        t = time.perf_counter()
        robot.can_pick(d)
        peer[ok].append(time.perf_counter() - t)
        reach._seed, reach._quick_reject = seed, reject
    return ours, peer


def skills(robot: MujocoRobot, seen) -> tuple[float, float, int]:
    wall = sim = 0.0
    n = 0
    for name, d in list(seen.items())[:2]:
        where = robot.locate(d.position)
        for a in (C.Action("go", (where,)), C.Action("pick", (name,)), C.Action("place", (name, where))):
            t, s = time.perf_counter(), robot.sim.time
            ok = robot.execute(a).ok
            wall, sim, n = wall + time.perf_counter() - t, sim + robot.sim.time - s, n + 1
            if not ok:
                break
    return wall, sim, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--template", default="hsr")
    args = ap.parse_args()
    template = load_template(args.template)
    ours_r, peer_r, ours_f, peer_f = [], [], {True: [], False: []}, {True: [], False: []}
    ours_s, peer_s = [], []
    wall = sim = 0.0
    count = 0
    tmp = Path(tempfile.mkdtemp())
    for seed in range(args.scenes):
        path = tmp / f"scene{seed}.json"
        path.write_text(json.dumps(generate_scene(template, seed)))
        robot = load_mujoco_scene(path, template, seed)
        slow = Sim(robot.layout, robot.spec, robot.setup.placements, fast_render=False)
        slow.data.qpos[:] = robot.sim.data.qpos
        slow.hold_posture()
        ours_r += render_detect(robot, robot.sim)
        peer_r += render_detect(robot, slow)
        ours, peer = scans(robot)
        ours_s += ours
        peer_s += peer
        ours, peer = feasibility(robot)
        for k in (True, False):
            ours_f[k] += ours[k]
            peer_f[k] += peer[k]
        w, s, n = skills(robot, robot.look())
        wall, sim, count = wall + w, sim + s, count + n
    print(f"render+detect 640x480  ours: {ms(ours_r)} | default quality: {ms(peer_r)} | "
          f"ratio {statistics.median(peer_r) / statistics.median(ours_r):.1f}x")
    print(f"head scan (7 views)    ours: {ms(ours_s)} | frame by frame: {ms(peer_s)} | "
          f"ratio {statistics.median(peer_s) / statistics.median(ours_s):.2f}x")
    for ok in (True, False):
        label = "reachable  " if ok else "unreachable"  # by our answer; the peer solved the same queries
        if ours_f[ok] and peer_f[ok]:
            print(f"feasibility {label} ours: {ms(ours_f[ok])} | unseeded placo: {ms(peer_f[ok])} | "
                  f"ratio {statistics.median(peer_f[ok]) / statistics.median(ours_f[ok]):.1f}x")
    allf = ours_f[True] + ours_f[False]
    print(f"feasibility all        ours: {ms(allf)} (budget: median 20 ms, p95 50 ms)")
    print(f"skills: {count} skills, {sim:.1f} s simulated in {wall:.1f} s wall: real-time factor {sim / wall:.1f}x")


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/world.py"))
