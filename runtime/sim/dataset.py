"""Every executed plan as a LeRobotDataset episode (v3.0, image features), with the real `lerobot`.

While a plan runs in MuJoCo, a frame is taken every 1/fps s of simulated time: the head camera's
RGB (`observation.images.head`, rendered at a lower resolution than vision's camera), the joint
positions (`observation.state`) and the position targets the skill controller commands
(`action`), both named as the robot template names its joints; the person's request is the
frame's `task` (with the person's guidance that led to the plan), and `plan_step` and `round` say
which action of which round it belongs to. Each round that executes a plan is one episode; its
outcome and success are columns of `meta/episodes/` (runtime/sim/dataset_meta.py, which also puts
right lerobot 0.4.4's image statistics), and `episodes.jsonl` beside the data holds its steps,
outcome, dialogue, and what a replay needs (`inteliplan episodes DIR --replay N`): the template,
scene and seed, the simulation's state at the start, when the hand's weld took or let go of an
object, each frame's time, and where the objects ended.

lerobot is imported here only, and only when a recorder is made: the runtime works without it.

Nothing recorded before is lost. A dataset grows by appending: the recorder copies the folder to a
staging folder beside it, adds the run's episodes there, finalises it (`close()`, also on Ctrl-C
or a failed episode: an unfinalised LeRobotDataset cannot be reopened), checks that it reads back
with every episode, and only then swaps it in. A run cut short keeps its interrupted episode,
marked `interrupted`; one cut inside lerobot's own writing leaves the folder as it was. One writer
at a time: a second is refused in one line (a lock file beside the folder).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from inteliplan.runtime.errors import InteLiPlanError
from inteliplan.runtime.outputs import prepare_output, swap_in, written_by_us
from inteliplan.runtime.sim.dataset_meta import mend

KIND = "lerobot-episodes"  # the manifest kind: runtime/outputs.py replaces only folders of this kind
SIDE_FILE = "episodes.jsonl"
REPO_ID = "inteliplan/episodes"  # a name only: nothing is pushed or fetched


class RecorderError(InteLiPlanError):
    pass


def import_lerobot():
    """`LeRobotDataset`, after the torchvision step (runtime/torchvision_ops.py)."""
    import importlib.util

    try:
        found = all(importlib.util.find_spec(m) is not None for m in ("torchvision", "lerobot"))
    except (ImportError, ValueError):  # hidden (a None in sys.modules) or broken
        found = False
    if not found:
        raise RecorderError("--lerobot needs lerobot 0.4.4 and torchvision 0.28: run scripts/setup.sh "
                            "(it installs them beside the CPU torch)")
    from inteliplan.runtime.torchvision_ops import ensure_torchvision_ops

    ensure_torchvision_ops()
    import datasets

    datasets.disable_progress_bars()  # a bar per episode saved; the caller shows its own progress
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset


def joint_names(spec) -> list[str]:
    """The joints a frame records, as the robot template names them: base, arm, head, gripper,
    then the joints that follow another (torso, second finger)."""
    return [*spec.base_joints, *spec.arm_joints, *spec.head_joints, spec.gripper["joint"], *spec.mimic]


@dataclass
class LeRobotRecorder:
    """One LeRobotDataset; `start_round` / `step` / `end_round` bracket each executed plan."""

    root: Path
    spec: object  # the robot template's RobotSpec
    fps: int = 10
    image_hw: tuple[int, int] = (120, 160)
    context: dict = field(default_factory=dict)  # per-episode facts the caller adds (scene, seed, case)
    force: bool = False

    def __post_init__(self):
        if self.fps <= 0 or min(self.image_hw) <= 0:
            raise RecorderError(f"fps and the image size must be positive, not {self.fps}, {self.image_hw}")
        self.root = prepare_output(self.root, KIND, self.force, flag="--lerobot")
        LeRobotDataset = import_lerobot()
        self._lock = _lock(self.root)
        self._stage = self.root.with_name(f".{self.root.name}.staging-{os.getpid()}")
        for stale in self.root.parent.glob(f".{self.root.name}.staging-*"):  # a killed run's: we hold the lock
            shutil.rmtree(stale, ignore_errors=True)
        self.names = joint_names(self.spec)
        try:
            self.dataset, self.before = self._open_stage(LeRobotDataset)
        except BaseException:
            self._release()
            raise
        self._sim = self._renderer = None
        self._open, self._active = True, False
        self.episodes = 0  # added by this run
        self.render_s = 0.0  # wall time spent rendering and adding frames

    def _open_stage(self, LeRobotDataset):
        """The staging copy to add to: the existing dataset's, or a new one; and its episode count."""
        h, w = self.image_hw
        features = {
            "observation.images.head": {"dtype": "image", "shape": (h, w, 3), "names": ["height", "width", "channels"]},
            "observation.state": {"dtype": "float32", "shape": (len(self.names),), "names": self.names},
            "action": {"dtype": "float32", "shape": (len(self.names),), "names": self.names},
            "plan_step": {"dtype": "int64", "shape": (1,), "names": None},
            "round": {"dtype": "int64", "shape": (1,), "names": None},
        }
        if written_by_us(self.root, KIND):  # ours: appended to, --force or not
            shutil.copytree(self.root, self._stage)
            dataset = LeRobotDataset(REPO_ID, root=self._stage)
            if dataset.fps != self.fps or dataset.meta.features["action"]["names"] != self.names:
                raise RecorderError(f"{self.root}: a dataset of another robot or rate ({dataset.fps} fps, joints "
                                    f"{dataset.meta.features['action']['names']}); choose another folder for --lerobot")
            dataset.start_image_writer(num_threads=1)
            return dataset, dataset.meta.total_episodes
        # PNG encoding in a writer thread: a frame then costs the render alone (4.5 ms, not 7).
        dataset = LeRobotDataset.create(REPO_ID, root=self._stage, fps=self.fps, features=features,
                                        robot_type=self.spec.folder.name,  # the robot's folder: hsr
                                        use_videos=False, image_writer_threads=1)
        (self._stage / "manifest.json").write_text(json.dumps(
            {"kind": KIND, "repo_id": REPO_ID, "fps": self.fps, "robot": self.spec.name, "joints": self.names},
            indent=2) + "\n")
        return dataset, 0

    # --- one executed plan -------------------------------------------------------------------
    def start_round(self, robot, task: str, round_index: int, steps: list[str]) -> None:
        import mujoco

        sim = getattr(robot, "sim", None)
        if sim is None:
            raise RecorderError("--lerobot records the MuJoCo world's camera and joints: use --world mujoco")
        if self._sim is not sim:
            self._close_renderer()
            h, w = self.image_hw
            self._renderer = mujoco.Renderer(sim.model, h, w)
            self._sim = sim
            self._index(sim)
        self._task, self._round, self._steps, self._step = task, round_index, list(steps), 0
        self._frames, self._active = 0, True
        self._robot, self._t0, self._times, self._events = robot, sim.time, [], []
        self._welded = sim.data.eq_active[self._welds].copy()
        self._start = {"qpos": sim.data.qpos.tolist(), "qvel": sim.data.qvel.tolist(),
                       "welds": {o: sim.model.eq_data[e].tolist() for o, e, on in
                                 zip(self._weld_objects, self._welds, self._welded, strict=True) if on}}
        every = max(1, round(1.0 / (self.fps * sim.model.opt.timestep)))
        sim.taps.append((every, self._capture))
        sim.taps.append((1, self._watch_welds))
        self._capture(sim)  # the frame the plan starts from

    def step(self, index: int) -> None:
        self._step = index

    def end_round(self, outcome: str, reason: str = "", dialogue: list[str] | None = None) -> None:
        if not self._active:  # no plan started executing this round
            return
        self._active = False
        sim = self._sim
        sim.taps[:] = [t for t in sim.taps if t[1] not in (self._capture, self._watch_welds)]
        self.dataset.save_episode()
        robot = self._robot
        line = {"episode_index": self.before + self.episodes, "task": self._task, "round": self._round,
                "steps": self._steps, "outcome": outcome, "reason": reason, "frames": self._frames,
                "dialogue": dialogue or [], **self.context,
                "template": template_ref(robot.template), "scene": robot.scene, "seed": robot.seed,
                "start": self._start, "welds": self._events, "frame_times": self._times,
                "duration": round(sim.time - self._t0, 6),
                "end": {o: sim.body_pos(o).tolist() for o in self._weld_objects}}
        with open(self._stage / SIDE_FILE, "a", encoding="utf-8") as f:
            f.write(json.dumps(line) + "\n")
        self.episodes += 1

    def _watch_welds(self, sim) -> None:
        """Each physics step: the hand's weld taking or letting go of an object is a command the
        joint targets do not hold (the grasp is a weld), so a replay needs when it happened."""
        now = sim.data.eq_active[self._welds]
        if not np.array_equal(now, self._welded):
            for k in np.flatnonzero(now != self._welded):
                e = self._welds[k]
                self._events.append([round(sim.time - self._t0, 6), self._weld_objects[k], bool(now[k]),
                                     sim.model.eq_data[e].tolist()])
            self._welded = now.copy()

    def _capture(self, sim) -> None:
        t0 = time.perf_counter()
        self._times.append(round(sim.time - self._t0, 6))
        self.dataset.add_frame({
            "observation.images.head": render_frame(self._renderer, sim, self.spec.camera.get("near", 0.1)),
            "observation.state": sim.data.qpos[self._qpos].astype(np.float32),
            "action": (sim.data.ctrl[self._ctrl] * self._ratio).astype(np.float32),
            "plan_step": np.array([self._step], dtype=np.int64),
            "round": np.array([self._round], dtype=np.int64),
            "task": self._task,
        })
        self._frames += 1
        self.render_s += time.perf_counter() - t0

    def _index(self, sim) -> None:
        """Where each recorded joint's position and commanded target live, looked up once per
        scene, not per frame: the actuator's target, or for a joint that follows another (the
        torso follows the arm lift), its source's target times the ratio."""
        self._qpos = np.array([sim.model.jnt_qposadr[sim.jid(j)] for j in self.names])
        sources = [self.spec.mimic.get(j, (j, 1.0)) for j in self.names]
        self._ctrl = np.array([sim.actuator(source) for source, _ in sources])
        self._ratio = np.array([ratio for _, ratio in sources])
        from inteliplan.runtime.sim.motion import weld_id

        self._weld_objects = list(sim.objects)
        self._welds = np.array([weld_id(sim, o) for o in self._weld_objects], dtype=np.int64)

    # --- the end -------------------------------------------------------------------------------
    def close(self) -> None:
        """Finalise the staging copy and swap it in where it reads back whole (idempotent)."""
        if not self._open:
            return
        self._open = False
        try:
            self._close_renderer()
            self.dataset.finalize()
            if self.episodes:
                mend(self._stage, read_side(self._stage), self.before)
            if self.episodes and _reads_back(self._stage, self.before + self.episodes):
                swap_in(self._stage, self.root)
            elif self.episodes:
                self.episodes = 0  # cut inside lerobot's writing: the folder stays as it was
        finally:
            shutil.rmtree(self._stage, ignore_errors=True)
            self._release()

    def _release(self) -> None:
        fcntl.flock(self._lock, fcntl.LOCK_UN)
        os.close(self._lock)

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> LeRobotRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _lock(root: Path) -> int:
    """An exclusive lock on the dataset, held while this recorder lives; another writer's is refused."""
    fd = os.open(root.with_name(f".{root.name}.lock"), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RecorderError(f"{root}: another run is recording into this dataset; wait for it to end, "
                            "or choose another folder for --lerobot") from None
    return fd


def render_frame(renderer, sim, near: float):
    """The head camera's RGB frame with its near plane at `near` metres. MuJoCo's own is 1% of the
    scene's extent (14.8 cm in the hsr apartment), which cuts away much of an object carried in
    front of the camera (its nearest point is about 10 cm away). Vision keeps MuJoCo's plane: at 5
    cm the robot's view changed and a fetch-me episode in 100 failed (docs/experiments.md). The
    plane is the model's, so it is set for this render and put back."""
    planes = sim.model.vis.map
    default = planes.znear
    planes.znear = near / sim.model.stat.extent
    try:
        renderer.update_scene(sim.data, camera="head_rgbd")
        return renderer.render()
    finally:
        planes.znear = default


def template_ref(template) -> str:
    """How a replay finds the template again: a packaged one by name (the dataset may move to
    another machine), any other by its folder."""
    from inteliplan.runtime.template import templates_root

    folder = Path(template.folder).resolve()
    return folder.name if folder.parent == Path(templates_root()).resolve() else str(folder)


def read_side(root: Path) -> list[dict]:
    """The dataset's episodes.jsonl, a dict per episode (none where it has no such file)."""
    path = root / SIDE_FILE
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def _reads_back(root: Path, episodes: int) -> bool:
    """Whether lerobot reads the folder with this many episodes, each with its line in the side file."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    try:
        meta = LeRobotDatasetMetadata(REPO_ID, root=root)
        lines = (root / SIDE_FILE).read_text(encoding="utf-8").splitlines()
    except Exception:  # noqa: BLE001 - any failure to read back means: do not swap it in
        return False
    return meta.total_episodes == episodes and len(lines) == episodes
