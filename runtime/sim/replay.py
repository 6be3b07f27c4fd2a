"""Replay a recorded episode: drive the MuJoCo HSR through its recorded actions alone.

The recording's commands are the `action` frames (the joint targets the skills set, at the
dataset's rate) and the hand's weld (the grasp), which `episodes.jsonl` logs with its time. A
replay rebuilds the scene from the same template, scene and seed, sets the simulation's state to
the episode's first one, then steps the physics with the targets interpolated between frames and
the welds taken and let go at their times; nothing of the planner or the skills runs. Where the
objects end is then compared with where the recording left them: that the actions made the
motion is shown by the objects ending where they did.

What a replay cannot reproduce is what the skills changed in the model itself: an injected
fault that jams a door (its damping) is not in the actions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from inteliplan.runtime.errors import ConfigError


@dataclass
class Replay:
    episode: int
    frames: int
    seconds: float  # simulated
    moved: dict[str, float]  # object -> how far the recording moved it (m)
    error: dict[str, float]  # object -> how far the replay ends from the recording's end (m)

    @property
    def largest(self) -> float:
        return max(self.error.values(), default=0.0)

    def lines(self) -> list[str]:
        out = [f"replayed episode {self.episode}: {self.frames} recorded actions, {self.seconds:.1f} s simulated"]
        for name, d in sorted(self.moved.items(), key=lambda kv: -kv[1]):
            out.append(f"  {name}: moved {100 * d:.1f} cm in the recording; the replay ends "
                       f"{1000 * self.error[name]:.2f} mm from where it did")
        still = [e for n, e in self.error.items() if n not in self.moved]
        out.append(f"  {len(still)} objects the recording left in place: the replay ends at most "
                   f"{1000 * max(still, default=0.0):.2f} mm from them")
        out.append(f"largest end error: {1000 * self.largest:.2f} mm")
        return out


def episode_actions(root: Path, episode: int) -> np.ndarray:
    """(frames, joints) of the episode's `action`, in frame order."""
    from inteliplan.runtime.sim.dataset_meta import episode_column

    return np.array(episode_column(root, "action", [episode]).get(episode, []), dtype=np.float64)


def replay(root: Path, line: dict, joints: list[str], moved_at_least: float = 0.01) -> Replay:
    """Drive a new simulation through the episode's recorded actions (see the module's text)."""
    from inteliplan.runtime.sim.mujoco_robot import mujoco_robot
    from inteliplan.runtime.template import load_template

    for key in ("template", "scene", "seed", "start", "welds", "frame_times", "duration", "end"):
        if key not in line:
            raise ConfigError(f"{root}: episode {line.get('episode_index')} was recorded without {key!r} "
                              "(an older recorder); record it again to replay it")
    actions = episode_actions(root, line["episode_index"])
    times = np.array(line["frame_times"], dtype=np.float64)
    if len(actions) != len(times) or not len(times):
        raise ConfigError(f"{root}: episode {line['episode_index']} has {len(actions)} action frames and "
                          f"{len(times)} frame times; the dataset and episodes.jsonl disagree")
    robot = mujoco_robot(line["scene"], load_template(Path(line["template"])), line["seed"])
    try:
        sim = robot.sim
        _set_start(sim, line["start"])
        actuated = [(k, sim.actuator(j)) for k, j in enumerate(joints) if j not in robot.spec.mimic]
        events = sorted(line["welds"])
        dt, t, steps = sim.model.opt.timestep, 0.0, math.ceil(line["duration"] / sim.model.opt.timestep - 1e-9)
        for _ in range(steps):
            while events and events[0][0] <= t + dt + 1e-9:  # a weld the recording saw after this step
                _, obj, on, data = events.pop(0)
                _weld(sim, obj, on, data)
            for k, a in actuated:
                sim.data.ctrl[a] = np.interp(t + dt, times, actions[:, k])
            sim.step(dt)
            t += dt
        start = {o: np.array(p, dtype=np.float64) for o, p in _start_positions(robot, line).items()}
        error = {o: float(np.linalg.norm(sim.body_pos(o) - np.array(p))) for o, p in line["end"].items()}
        moved = {o: float(np.linalg.norm(np.array(p) - start[o])) for o, p in line["end"].items()}
        return Replay(line["episode_index"], len(times), t, {o: d for o, d in moved.items() if d >= moved_at_least},
                      error)
    finally:
        robot.close()


def _set_start(sim, start: dict) -> None:
    from inteliplan.runtime.sim.motion import weld_id

    if len(start["qpos"]) != sim.model.nq or len(start["qvel"]) != sim.model.nv:
        raise ConfigError(f"the recorded state has {len(start['qpos'])} positions, the rebuilt scene "
                          f"{sim.model.nq}: the template changed since the recording")
    sim.data.qpos[:] = start["qpos"]
    sim.data.qvel[:] = start["qvel"]
    for obj in sim.objects:
        sim.data.eq_active[weld_id(sim, obj)] = 0
    for obj, data in start["welds"].items():
        _weld(sim, obj, True, data)
    sim.hold_posture()  # targets at the start's positions, and mj_forward


def _weld(sim, obj: str, on: bool, data: list[float]) -> None:
    from inteliplan.runtime.sim.motion import weld_id

    e = weld_id(sim, obj)
    if on:
        sim.model.eq_data[e] = data
    sim.data.eq_active[e] = int(on)


def _start_positions(robot, line: dict) -> dict[str, list[float]]:
    """Where each object stood at the episode's start: its free joint's position in the state."""
    sim = robot.sim
    qpos = line["start"]["qpos"]
    return {o: qpos[sim.model.jnt_qposadr[sim.jid(o)]:][:3] for o in line["end"]}
