"""Executed plans recorded as LeRobot episodes, reopened and batched with the real `lerobot`."""

import json
import os
import subprocess
import sys

import pytest

from inteliplan.runtime.contract import parse_reply
from tests.runtime.sim.conftest import HSR, hsr_robot

if not os.environ.get("CI"):  # setup installs lerobot, so CI runs these; elsewhere they may skip
    pytest.importorskip("lerobot")

os.environ["HF_HUB_OFFLINE"] = "1"  # the folder is the dataset: never the Hub


class Replies:
    """Stands in for the planner: the given replies in order."""

    def __init__(self, *replies):
        self.template, self.replies = HSR, list(replies)

    def query(self, inputs, constrained=None, on_text=None):
        from inteliplan.runtime.planner import PlanResult

        text = "<robot>: " + self.replies.pop(0)
        return PlanResult(text, parse_reply(text), None, True, {"planner_s": 0.0})


class Interrupting:
    """A robot whose n-th action is a Ctrl-C."""

    def __init__(self, robot, n):
        self.robot, self.n = robot, n

    def execute(self, action):
        self.n -= 1
        if self.n == 0:
            raise KeyboardInterrupt
        return self.robot.execute(action)

    def __getattr__(self, name):
        return getattr(self.robot, name)


def record(tmp_path, scene_file, interrupt_at=None):
    """Two rounds that execute a plan: a pick that fails (the fault), then the fetch."""
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.sim.dataset import LeRobotRecorder

    robot = hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}], faults={"pick": "slip"})
    plan = "go(dining_table), pick(apple), go(user), place(apple, user)"
    with LeRobotRecorder(tmp_path / "episodes", robot.spec, image_hw=(48, 64), context={"case": "visible"}) as rec:
        runner = Interrupting(robot, interrupt_at) if interrupt_at else robot
        episode = run_episode(Replies(plan, "pick(apple), go(user), place(apple, user)"), runner,
                              "bring me the apple", ScriptedPerson(["try again"]), say=lambda s: None,
                              recorder=rec)
    return rec, episode


def reopen(rec, **kw):
    from inteliplan.runtime.sim.dataset import REPO_ID, import_lerobot

    return import_lerobot()(REPO_ID, root=rec.root, **kw)


def test_executed_plans_reopen_as_a_lerobot_dataset_and_batch(tmp_path, scene_file):
    import torch

    from inteliplan.runtime.sim.dataset import joint_names

    rec, episode = record(tmp_path, scene_file)
    assert episode.status == "success" and rec.episodes == 2
    ds = reopen(rec)
    assert ds.meta.total_episodes == 2 and ds.fps == 10 and ds.num_frames > 100  # 10 Hz of simulated motion
    assert ds.meta.robot_type == "hsr"  # info.json names the robot (its template folder)
    names = joint_names(rec.spec)
    assert ds.meta.features["observation.state"]["names"] == names == ds.meta.features["action"]["names"]
    assert "torso_lift_joint" in names and "base_x_joint" in names and "head_pan_joint" in names
    first = ds[0]
    assert first["task"] == "bring me the apple" and first["observation.images.head"].shape == (3, 48, 64)
    assert float(first["observation.images.head"].min()) >= 0.0 and float(first["observation.images.head"].max()) <= 1
    # The plan's steps, in order, within each episode; the base moved during the first one's go.
    ends = [ds.meta.episodes[i]["dataset_to_index"] for i in range(2)]
    steps = [int(ds[i]["plan_step"].reshape(-1)[0]) for i in range(ends[0])]
    assert steps == sorted(steps) and steps[0] == 0 and steps[-1] == 1  # go, then the pick that slipped
    x = names.index("base_x_joint")
    assert abs(float(ds[ends[0] - 1]["observation.state"][x] - first["observation.state"][x])) > 1.0
    side = [json.loads(line) for line in (rec.root / "episodes.jsonl").read_text().splitlines()]
    assert [e["outcome"] for e in side] == ["pick(apple) failed", "success"]
    assert side[0]["steps"][1] == "pick(apple)" and "slipped" in side[0]["reason"] and side[1]["round"] == 2
    assert side[1]["case"] == "visible" and side[1]["dialogue"][0].startswith("user: bring me the apple | robot: go(")
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True)))
    assert batch["observation.state"].shape == (8, len(names)) and len(batch["task"]) == 8


def test_image_statistics_are_the_pixels_and_each_episode_says_how_it_ended(tmp_path, scene_file):
    """lerobot 0.4.4's image stats overflow uint8 (std ~0.02, per episode 0); ours are the
    pixels' own, within 1% of numpy's over every frame lerobot loads back."""
    import numpy as np
    import pyarrow.parquet as pq
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from inteliplan.runtime.sim.dataset import REPO_ID

    rec, _ = record(tmp_path, scene_file)
    ds = reopen(rec)
    pixels = np.stack([ds[i]["observation.images.head"].numpy() for i in range(ds.num_frames)])  # N, 3, H, W
    key = "observation.images.head"
    stats = ds.meta.stats[key]
    for stat, want in (("mean", pixels.mean(axis=(0, 2, 3))), ("std", pixels.std(axis=(0, 2, 3)))):
        got = np.asarray(stats[stat]).reshape(3)
        assert np.all(np.abs(got - want) <= 0.01 * want), (stat, got, want)
    assert np.allclose(np.asarray(stats["min"]).reshape(3), pixels.min(axis=(0, 2, 3)))
    assert float(np.asarray(stats["std"]).min()) > 0.1  # not lerobot's ~0.02
    table = pq.read_table(next(rec.root.glob("meta/episodes/*/*.parquet")))
    ends = [ds.meta.episodes[i]["dataset_to_index"] for i in range(2)]
    first = pixels[: ends[0]]
    got = np.asarray(table.column(f"stats/{key}/std")[0].as_py()).reshape(3)
    assert np.allclose(got, first.std(axis=(0, 2, 3)), rtol=0.01)
    meta = LeRobotDatasetMetadata(REPO_ID, root=rec.root)
    assert [meta.episodes[i]["success"] for i in range(2)] == [False, True]
    assert [meta.episodes[i]["outcome"] for i in range(2)] == ["pick(apple) failed", "success"]
    # the second round's plan came from the person's "try again": its task says so
    assert ds[ends[0]]["task"] == "bring me the apple. try again" and ds[0]["task"] == "bring me the apple"


def test_a_replay_of_the_recorded_actions_ends_where_the_recording_did(tmp_path, scene_file, capsys):
    """The actions (joint targets and the hand's weld) made the motion: replayed alone, in a
    rebuilt scene, the apple ends within a millimetre of where it did; without the welds it stays."""
    from inteliplan.cli import main
    from inteliplan.runtime.sim.replay import replay

    rec, _ = record(tmp_path, scene_file)
    assert main(["episodes", str(rec.root), "--replay", "1"]) == 0
    out = capsys.readouterr().out
    assert "apple: moved" in out and "largest end error" in out
    lines = [json.loads(x) for x in (rec.root / "episodes.jsonl").read_text().splitlines()]
    joints = json.loads((rec.root / "manifest.json").read_text())["joints"]
    # the pick's weld and the place's release (the slip let go before a physics step: no weld acted)
    assert [(obj, on) for _, obj, on, _ in lines[1]["welds"]] == [("apple", True), ("apple", False)]
    for line in lines:
        assert replay(rec.root, line, joints).largest < 0.001
    assert "apple" in replay(rec.root, lines[1], joints).moved  # the delivery
    assert replay(rec.root, {**lines[1], "welds": []}, joints).error["apple"] > 0.1  # the weld is a command
    assert main(["episodes", str(rec.root), "--replay", "7"]) == 2
    assert "no episode 7" in capsys.readouterr().err


def test_a_carried_object_renders_whole_in_the_recorded_frames(scene_file):
    """MuJoCo's near plane is 1% of the scene's extent (~15 cm), inside which the carried apple is
    cut away; the recorder renders with robot.json's `near` (5 cm) and leaves vision's plane as it was."""
    import mujoco
    import numpy as np

    from inteliplan.runtime.sim.dataset import render_frame

    robot = hsr_robot(scene_file, [], start={"holding": "apple"})
    sim = robot.sim
    default = sim.model.vis.map.znear
    assert default * sim.model.stat.extent > 0.1 > robot.spec.camera["near"] == 0.05
    renderer = mujoco.Renderer(sim.model, 120, 160)
    near = render_frame(renderer, sim, robot.spec.camera["near"])
    assert sim.model.vis.map.znear == default  # vision's plane is put back
    cut = render_frame(renderer, sim, default * sim.model.stat.extent)
    assert np.abs(near.astype(int) - cut.astype(int)).sum(axis=2).astype(bool).mean() > 0.01  # > 1% of pixels differ
    renderer.close()
    robot.close()


def test_an_act_policy_takes_a_training_step_on_the_recorded_features(tmp_path, scene_file):
    """lerobot's ACT, made tiny, built from the dataset's own features: one forward and backward
    on a batch of action chunks. `lerobot.policies`' __init__ imports every policy, and GR00T's
    fails under transformers 5, so the ACT modules are imported without that __init__."""
    import importlib.util
    import types

    import torch

    rec, _ = record(tmp_path, scene_file)
    ds = reopen(rec, delta_timestamps={"action": [0.0, 0.1, 0.2]})
    if "lerobot.policies" not in sys.modules:
        pkg = types.ModuleType("lerobot.policies")
        pkg.__path__ = [os.path.join(os.path.dirname(importlib.util.find_spec("lerobot").origin), "policies")]
        sys.modules["lerobot.policies"] = pkg
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy

    features = dataset_to_policy_features(ds.meta.features)
    assert features["observation.images.head"].type is FeatureType.VISUAL
    cfg = ACTConfig(input_features={k: f for k, f in features.items() if f.type is not FeatureType.ACTION},
                    output_features={k: f for k, f in features.items() if f.type is FeatureType.ACTION},
                    chunk_size=3, n_action_steps=3, dim_model=32, n_heads=2, dim_feedforward=64,
                    n_encoder_layers=1, n_decoder_layers=1, use_vae=False, pretrained_backbone_weights=None,
                    device="cpu")
    policy = ACTPolicy(cfg)
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4, shuffle=True)))
    assert batch["action"].shape == (4, 3, len(rec.names))
    loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss) and any(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.parameters())


def test_ctrl_c_mid_plan_still_leaves_a_dataset_that_reopens(tmp_path, scene_file):
    with pytest.raises(KeyboardInterrupt):
        record(tmp_path, scene_file, interrupt_at=2)  # during the first round's pick
    from inteliplan.runtime.sim.dataset import REPO_ID, import_lerobot

    ds = import_lerobot()(REPO_ID, root=tmp_path / "episodes")
    assert ds.meta.total_episodes == 1 and ds.num_frames > 10
    side = json.loads((tmp_path / "episodes" / "episodes.jsonl").read_text())
    assert side["outcome"] == "interrupted"


def test_the_episodes_command_summarises_and_draws_a_contact_sheet(tmp_path, scene_file, capsys):
    from inteliplan.cli import main

    rec, _ = record(tmp_path, scene_file)
    assert main(["episodes", str(rec.root), "--frames", "3"]) == 0
    out = capsys.readouterr().out
    assert "2 episodes" in out and "bring me the apple" in out and "success by case: visible 50% of 2" in out
    sheet = rec.root / "contact_sheet.png"
    assert sheet.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["episodes", str(tmp_path)]) == 2  # not a recorded folder: one line, no traceback
    assert "no recorded episodes here" in capsys.readouterr().err


def test_a_folder_the_toolkit_did_not_write_is_refused(tmp_path):
    from inteliplan.runtime.outputs import OutputError
    from inteliplan.runtime.sim.dataset import LeRobotRecorder

    (tmp_path / "mine.txt").write_text("keep me")
    with pytest.raises(OutputError, match="did not write"):
        LeRobotRecorder(tmp_path, HSR)
    assert (tmp_path / "mine.txt").read_text() == "keep me"


def test_the_runtime_works_without_lerobot(tmp_path):
    """With lerobot and torchvision hidden, a symbolic episode runs, and asking to record says
    what to install, in one line."""
    code = """
import sys
sys.modules["lerobot"] = None
sys.modules["torchvision"] = None
from inteliplan.runtime.episode import run_episode
from inteliplan.runtime.persons import ScriptedPerson
from inteliplan.runtime.symbolic_world import WorldState
from inteliplan.runtime.template import load_template
from inteliplan.runtime.symbolic_robot import SymbolicRobot
from inteliplan.runtime.contract import parse_reply
from inteliplan.runtime.planner import PlanResult
t = load_template("hsr")
text = "<robot>: go(dining_table), pick(apple), go(user), place(apple, user)"
class Once:
    template = t
    def query(self, inputs, constrained=None, on_text=None):
        return PlanResult(text, parse_reply(text), None, True, {"planner_s": 0.0})
robot = SymbolicRobot(t, WorldState("home", None, {"apple": "dining_table"}, frozenset()))
e = run_episode(Once(), robot, "bring me the apple", ScriptedPerson([]), say=lambda s: None)
print(e.status)
from inteliplan.runtime.sim.dataset import LeRobotRecorder, RecorderError
try:
    LeRobotRecorder(sys.argv[1], t)
except RecorderError as err:
    print("refused:", err)
"""
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "ds")], capture_output=True, text=True,
                         cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(__file__)))))
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines()[0] == "success"
    assert "refused: --lerobot needs lerobot" in out.stdout


def test_a_dataset_grows_by_appending_and_an_interrupted_run_replaces_nothing(tmp_path, scene_file):
    """The Ctrl-C case: a finished dataset of two episodes, then a run cut short. The earlier
    episodes stay, the interrupted one is added and marked; the side file and lerobot agree."""
    record(tmp_path, scene_file)
    with pytest.raises(KeyboardInterrupt):
        record(tmp_path, scene_file, interrupt_at=2)
    rec, _ = record(tmp_path, scene_file)
    ds = reopen(rec)
    lines = [json.loads(x) for x in (rec.root / "episodes.jsonl").read_text().splitlines()]
    assert ds.meta.total_episodes == 5 == len(lines)
    assert [x["episode_index"] for x in lines] == [0, 1, 2, 3, 4]
    assert [x["outcome"] for x in lines] == ["pick(apple) failed", "success", "interrupted",
                                              "pick(apple) failed", "success"]
    assert not list(tmp_path.glob(".episodes.staging-*"))


def test_a_second_writer_is_refused_and_a_cut_inside_lerobot_keeps_the_folder(tmp_path, scene_file, monkeypatch):
    from inteliplan.runtime.sim.dataset import LeRobotRecorder, RecorderError

    rec, _ = record(tmp_path, scene_file)
    before = sorted(p.relative_to(rec.root) for p in rec.root.rglob("*"))
    spec = HSR_SPEC(scene_file)
    with LeRobotRecorder(rec.root, spec), pytest.raises(RecorderError, match="another run is recording"):
        LeRobotRecorder(rec.root, spec)
    # a Ctrl-C inside lerobot's own save: the folder is as it was, and the next run appends
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    def cut(self, *a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(LeRobotDataset, "save_episode", cut)
    with pytest.raises(KeyboardInterrupt):
        record(tmp_path, scene_file)
    assert sorted(p.relative_to(rec.root) for p in rec.root.rglob("*")) == before
    monkeypatch.undo()
    assert reopen(rec).meta.total_episodes == 2


def HSR_SPEC(scene_file):  # noqa: N802 - the robot's spec, as the recorder takes it
    return hsr_robot(scene_file, [{"name": "apple", "at": "dining_table"}]).spec
