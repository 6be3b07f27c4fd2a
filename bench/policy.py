"""A learned policy in the loop: record pick demonstrations, train ACT with `lerobot-train`, run it
closed-loop in MuJoCo on the pick of the same scenes, and report its success rate beside the
pick skill's (the skill made the demonstrations: it is the peer).

Run it in lerobot's venv (`scripts/setup.sh --lerobot`), offline:

    .venv-lerobot/bin/python bench/policy.py                      # 20 demonstrations, 20 minutes of training
    .venv-lerobot/bin/python bench/policy.py --episodes 4 --minutes 1 --small   # the loop, quickly

1. **Demonstrations.** Scene i puts the object on the surface (placed by seed i) with the robot
   at that surface; the pick skill runs (its head scan, approach, grasp and lift), recorded by
   the toolkit's recorder as one LeRobot episode each.
2. **Training.** `lerobot-train --policy.type=act`, on the CPU, with no pretrained backbone
   (nothing downloads). A 10-step run first measures the step time, so that the real run takes
   as many steps as `--minutes` allow.
3. **The loop.** For each scene, at the dataset's rate: the head camera's frame and the joint
   positions go through the checkpoint's own pre-processor to `select_action`, the action
   (joint targets) through its post-processor to the actuators, and the physics runs 1/fps s.
   The grasp is a weld, as in the skills: it takes the object when the commanded gripper closes
   with the object between the fingers, and lets go when it opens. An episode succeeds when the
   hand holds the object 5 cm above where it lay, within 1.5x the demonstration's length.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ["HF_HUB_OFFLINE"] = "1"  # the dataset and the policy are folders: never the Hub
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LIFTED = 0.05  # m above where the object lay: the pick succeeded
SMALL = ["--policy.dim_model=32", "--policy.n_heads=2", "--policy.dim_feedforward=64",
         "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.use_vae=false"]


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=20, help="demonstrations, and scenes the policy runs on")
    p.add_argument("--minutes", type=float, default=20.0, help="training time (the step count follows from it)")
    p.add_argument("--object", default="apple")
    p.add_argument("--at", default="dining_table", help="the surface it lies on, where the robot stands")
    p.add_argument("--template", default="hsr")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--chunk", type=int, default=10, help="ACT's action chunk (and steps run per chunk)")
    p.add_argument("--small", action="store_true", help="a tiny ACT: the loop runs, the policy learns little")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "policy")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="run this trained policy on --out's demonstrations instead of recording and training")
    args = p.parse_args()
    if args.episodes < 1 or args.minutes <= 0 or args.batch < 1 or args.chunk < 1:
        p.error("--episodes, --minutes, --batch and --chunk must be positive")
    return args


def scene(args) -> dict:  # the object's place on the surface comes from the robot's seed
    return {"robot": {"at": args.at, "holding": None}, "objects": [{"name": args.object, "at": args.at}]}


def record(args, template) -> tuple[Path, list[dict]]:
    """One pick demonstration per scene; returns the dataset and its episodes.jsonl lines."""
    from inteliplan.runtime.contract import Action
    from inteliplan.runtime.sim.dataset import LeRobotRecorder, read_side
    from inteliplan.runtime.sim.mujoco_robot import mujoco_robot

    root = args.out / "demos"
    shutil.rmtree(root, ignore_errors=True)  # this bench's own folder: its demonstrations only
    recorder = None
    try:
        for i in tqdm(range(args.episodes), desc="demonstrations"):
            robot = mujoco_robot(scene(args), template, args.seed + i)
            recorder = recorder or LeRobotRecorder(root, robot.spec, force=True, context={"case": "pick"})
            recorder.context = {"case": "pick", "scene_index": i}
            recorder.start_round(robot, f"pick up the {args.object}", 1, [f"pick({args.object})"])
            result = robot.execute(Action("pick", (args.object,)))
            recorder.end_round("success" if result.ok else f"pick({args.object}) failed", result.reason)
            robot.close()
    finally:
        if recorder is not None:
            recorder.close()
    return root, read_side(root)


def train(args, data: Path) -> tuple[Path, int, float, float]:
    """lerobot-train for as many steps as --minutes allow: (checkpoint, steps, wall s, last loss)."""
    def run(steps: int, out: Path) -> tuple[str, float]:
        cmd = [str(Path(sys.prefix) / "bin" / "lerobot-train"), "--dataset.repo_id=inteliplan/episodes",
               f"--dataset.root={data}", "--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false",
               "--policy.pretrained_backbone_weights=null", f"--policy.chunk_size={args.chunk}",
               f"--policy.n_action_steps={args.chunk}", *(SMALL if args.small else []), f"--steps={steps}",
               f"--batch_size={args.batch}", "--num_workers=0", f"--save_freq={steps}", "--log_freq=10",
               "--wandb.enable=false", "--eval_freq=0", f"--output_dir={out}", f"--seed={args.seed}"]
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"bench/policy.py: lerobot-train failed:\n{(done.stdout + done.stderr)[-3000:]}")
        return done.stdout + done.stderr, time.perf_counter() - t0

    log, _ = run(10, args.out / "calibrate")
    per_step = statistics.median(float(u) + float(d) for u, d in re.findall(r"updt_s:([\d.]+) data_s:([\d.]+)", log))
    steps = max(10, int(args.minutes * 60 / per_step))
    print(f"training: {per_step:.2f} s a step (batch {args.batch}) -> {steps} steps in {args.minutes:g} min")
    log, wall = run(steps, args.out / "act")
    losses = [float(x) for x in re.findall(r"loss:([\d.]+)", log)]
    return args.out / "act" / "checkpoints" / "last" / "pretrained_model", steps, wall, losses[-1]


def load_policy(model: Path):
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    policy = ACTPolicy.from_pretrained(str(model))
    policy.eval()
    return (policy, *make_pre_post_processors(policy.config, pretrained_path=str(model)))


def open_loop(args, model: Path, episodes: int = 3) -> tuple[float, float]:
    """The policy fed the demonstrations' own frames: the mean absolute error of its action
    against the recorded one, over joints and frames, beside holding still (the target = the
    joints' positions): what it learned, apart from where its own actions take it. (A median is
    0 for holding still: most joints are still in most frames.)"""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    policy, pre, post = load_policy(model)
    data = LeRobotDataset("inteliplan/episodes", root=args.out / "demos")
    errors, still = [], []
    for e in range(min(episodes, data.meta.total_episodes)):
        policy.reset()
        first, last = data.meta.episodes[e]["dataset_from_index"], data.meta.episodes[e]["dataset_to_index"]
        for i in range(first, last):
            frame = data[i]
            with torch.no_grad():
                action = post(policy.select_action(pre({k: frame[k] for k in ("observation.images.head",
                                                                               "observation.state", "task")})))
            errors.append((action.reshape(-1) - frame["action"]).abs().numpy())
            still.append((frame["observation.state"] - frame["action"]).abs().numpy())
    return float(np.mean(np.concatenate(errors))), float(np.mean(np.concatenate(still)))


def rollout(args, template, model: Path, demos: list[dict]) -> list[dict]:
    """Each scene once, closed-loop (see the module's text)."""
    import mujoco
    import torch

    from inteliplan.runtime.sim.dataset import joint_names, render_frame
    from inteliplan.runtime.sim.motion import attach, detach, in_grasp
    from inteliplan.runtime.sim.mujoco_robot import mujoco_robot

    policy, pre, post = load_policy(model)
    info = json.loads((args.out / "demos" / "meta" / "info.json").read_text())
    fps, (h, w, _) = info["fps"], info["features"]["observation.images.head"]["shape"]
    results = []
    for i, demo in enumerate(tqdm(demos, desc="policy episodes")):
        robot = mujoco_robot(scene(args), template, args.seed + i)
        sim, spec, obj = robot.sim, robot.spec, args.object
        names = joint_names(spec)
        qpos = [sim.model.jnt_qposadr[sim.jid(j)] for j in names]
        actuated = [(k, sim.actuator(j)) for k, j in enumerate(names) if j not in spec.mimic]
        grip = names.index(spec.gripper["joint"])
        middle = (spec.gripper["open"] + spec.gripper["closed"]) / 2
        renderer = mujoco.Renderer(sim.model, h, w)
        start_z, held, closest, latencies = float(sim.body_pos(obj)[2]), False, float("inf"), []
        policy.reset()
        for _ in range(int(1.5 * demo["frames"])):
            frame = render_frame(renderer, sim, spec.camera.get("near", 0.1))  # as the recorder renders
            image = torch.from_numpy(frame.copy()).permute(2, 0, 1).float() / 255.0
            state = torch.from_numpy(sim.data.qpos[qpos].astype(np.float32))
            t0 = time.perf_counter()
            with torch.no_grad():
                action = post(policy.select_action(pre({"observation.images.head": image,
                                                        "observation.state": state,
                                                        "task": demo["task"]})))
            latencies.append(time.perf_counter() - t0)
            action = action.reshape(-1).numpy()
            for k, a in actuated:
                sim.data.ctrl[a] = action[k]
            closing = action[grip] < middle
            if closing and not held and in_grasp(sim, obj, spec.gripper["open"]):
                attach(sim, obj)
                held = True
            elif held and not closing:
                detach(sim, obj)
                held = False
            sim.step(1.0 / fps)
            gp, _ = sim.frame_pose(spec.grasp_frame)
            closest = min(closest, float(np.linalg.norm(gp - sim.body_pos(obj))))
        lifted = float(sim.body_pos(obj)[2]) - start_z
        results.append({"scene": i, "success": held and lifted >= LIFTED, "lifted_m": lifted,
                        "closest_m": closest, "latencies": latencies})
        renderer.close()
        robot.close()
    return results


def main() -> int:
    from inteliplan.runtime.template import load_template

    args = parse_args()
    if not (Path(sys.prefix) / "bin" / "lerobot-train").exists():
        raise SystemExit("bench/policy.py: run it with .venv-lerobot/bin/python (scripts/setup.sh --lerobot)")
    template = load_template(args.template)
    t0 = time.perf_counter()
    if args.checkpoint is None:
        data, demos = record(args, template)
    else:
        from inteliplan.runtime.sim.dataset import read_side

        demos = read_side(args.out / "demos")
    skill = sum(d["outcome"] == "success" for d in demos)
    frames = [d["frames"] for d in demos]
    print(f"demonstrations: {len(demos)} picks of the {args.object} on the {args.at}, the skill succeeded in "
          f"{skill}; {sum(frames)} frames (per episode {min(frames)}-{max(frames)}), {time.perf_counter() - t0:.0f} s")
    if args.checkpoint is None:
        model, steps, wall, loss = train(args, data)
        print(f"lerobot-train: {steps} steps in {wall / 60:.1f} min, last logged loss {loss:.3f}; checkpoint {model}")
    else:
        model = args.checkpoint
    err, still = open_loop(args, model)
    print(f"open loop on 3 demonstrations' own frames: the action's mean absolute error {err:.4f} (rad or m), "
          f"holding still's {still:.4f} (ratio {still / err if err else float('inf'):.2f})")
    results = rollout(args, template, model, demos)
    ok = sum(r["success"] for r in results)
    lat = sorted(x for r in results for x in r["latencies"])
    closest = [r["closest_m"] for r in results]
    print(f"policy closed-loop: {ok} of {len(results)} picks ({100 * ok / len(results):.0f}%); the pick skill "
          f"{skill} of {len(demos)}: ratio {ok / skill if skill else float('nan'):.2f}")
    print(f"  the hand came within {100 * statistics.median(closest):.1f} cm of the object (median; best "
          f"{100 * min(closest):.1f} cm); lifted at most {100 * max(r['lifted_m'] for r in results):.1f} cm")
    print(f"  select_action: p50 {1000 * lat[len(lat) // 2]:.1f} ms, p99 {1000 * lat[int(0.99 * (len(lat) - 1))]:.1f} "
          f"ms, max {1000 * lat[-1]:.1f} ms over {len(lat)} calls")
    return 0


if __name__ == "__main__":
    sys.exit(main())
