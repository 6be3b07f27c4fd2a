"""The chain a robot-learning user runs, shortened: record, `lerobot-train` offline as installed
(in .venv-lerobot, made by `scripts/setup.sh --lerobot`), reload the checkpoint, replay."""

import json
import os
import subprocess
from pathlib import Path

import pytest

from tests.runtime.sim.test_dataset import record

ROOT = Path(__file__).resolve().parents[3]
VENV = ROOT / ".venv-lerobot"
if not (VENV / "bin" / "lerobot-train").exists():
    if os.environ.get("CI"):  # scripts/test.sh makes it: in CI its absence is a failure
        raise RuntimeError(f"{VENV}: missing; scripts/test.sh runs scripts/setup.sh --lerobot")
    pytest.skip("no .venv-lerobot (scripts/setup.sh --lerobot)", allow_module_level=True)

# ACT made small for a CPU test: the chain, not the policy, is what is checked here
TINY = ["--policy.dim_model=32", "--policy.n_heads=2", "--policy.dim_feedforward=64",
        "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.chunk_size=5",
        "--policy.n_action_steps=5", "--policy.use_vae=false"]

RELOAD = """
import sys, torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.act.modeling_act import ACTPolicy
policy = ACTPolicy.from_pretrained(sys.argv[1])
policy.eval()
frame = LeRobotDataset("inteliplan/episodes", root=sys.argv[2])[0]
batch = {k: v.unsqueeze(0) for k, v in frame.items() if k.startswith("observation.")}
with torch.no_grad():
    action = policy.select_action(batch)
print(type(policy).__name__, tuple(action.shape))
"""


def lerobot(*args, **kw):
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600, **kw)


def test_record_train_with_lerobot_train_reload_and_replay(tmp_path, scene_file, capsys):
    from inteliplan.cli import main

    rec, _ = record(tmp_path, scene_file)
    out = tmp_path / "act"
    run = lerobot(VENV / "bin" / "lerobot-train", "--dataset.repo_id=inteliplan/episodes",
                  f"--dataset.root={rec.root}", "--policy.type=act", "--policy.device=cpu",
                  "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null", *TINY,
                  "--steps=2", "--batch_size=2", "--num_workers=0", "--save_freq=2", "--log_freq=1",
                  "--wandb.enable=false", "--eval_freq=0", f"--output_dir={out}")
    assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]
    model = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((model / "config.json").read_text())["type"] == "act"  # draccus 0.10.0 writes it
    reload = lerobot(VENV / "bin" / "python", "-c", RELOAD, model, rec.root)
    assert reload.returncode == 0, reload.stderr[-3000:]
    assert reload.stdout.split()[-3:] == ["ACTPolicy", "(1,", f"{len(rec.names)})"]
    assert main(["episodes", str(rec.root), "--replay", "1"]) == 0
    assert "largest end error: 0." in capsys.readouterr().out  # under a millimetre


def test_the_policy_loop_runs_closed_loop_in_mujoco(tmp_path):
    """bench/policy.py end to end, as small as it goes: one demonstration, a few steps of a tiny
    ACT, the policy driving the robot; the report says how many picks it made (likely 0)."""
    import re

    run = lerobot(VENV / "bin" / "python", ROOT / "bench" / "policy.py", "--episodes", "1", "--minutes", "0.05",
                  "--small", "--batch", "2", "--out", tmp_path)
    assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]
    assert re.search(r"demonstrations: 1 picks of the apple on the dining_table, the skill succeeded in 1;", run.stdout)
    assert re.search(r"policy closed-loop: [01] of 1 picks", run.stdout), run.stdout[-2000:]
    assert re.search(r"select_action: p50 [\d.]+ ms, p99 [\d.]+ ms, max [\d.]+ ms over \d+ calls", run.stdout)
