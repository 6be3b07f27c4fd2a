"""`MujocoRobot`: the `Robot` the planner talks to, as a simulated HSR in MuJoCo.

observe() turns the head through a short scan, detects objects in the rendered images and asks
placo whether each one can be grasped; robot_state() reports where the base stands and what the
gripper holds; execute() runs one skill's motion in physics (skill_motions.py). Partial observability is
real: what the camera does not see is not reported.
"""

from __future__ import annotations

import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from inteliplan.runtime import contract as C
from inteliplan.runtime.errors import UserInputError
from inteliplan.runtime.robot_interface import Robot, SkillResult
from inteliplan.runtime.scene_files import check_scene, read_scene
from inteliplan.runtime.sim.build import load_robot_spec
from inteliplan.runtime.sim.feasibility import Reach, Reachability, grasp_target
from inteliplan.runtime.sim.layout import load_layout
from inteliplan.runtime.sim.motion import attach, drive
from inteliplan.runtime.sim.scene_setup import SceneSetup, find_spot, setup_scene
from inteliplan.runtime.sim.sim import Sim, wrap
from inteliplan.runtime.sim.skill_motions import MOTIONS, check_motions
from inteliplan.runtime.sim.vision import (
    Detection,
    Detector,
    Frame,
    SegmentationDetector,
    capture,
    lateral,
    object_geoms,
    start_capture,
)
from inteliplan.runtime.skills import SKILLS, Hand, after, misplaced
from inteliplan.runtime.symbolic_world import HAND, SIDES, WorldState, base_name
from inteliplan.runtime.template import Template

# (pan, tilt): two rows across the room, the second back the way the first came (the head does not
# swing back across the room between them: 0.6 s less head motion to simulate), then one steep
# look at what is right in front.
SCAN = ((-0.9, -0.2), (0.0, -0.2), (0.9, -0.2), (0.9, -0.6), (0.0, -0.6), (-0.9, -0.6), (0.0, -1.0))
# The bearing (rad, from the base's heading) up to which a furniture centre lies inside the scan:
# pans of 0.9 plus half the head camera's ~60 degree horizontal view, less a margin for the width.
COVER = 1.3
YAW_LIMIT = 6.2  # rad: inside the base yaw joint's range (+-6.3)


@dataclass(frozen=True)
class Observation:
    joints: dict[str, float]
    rgb: np.ndarray
    depth: np.ndarray
    detections: list[Detection]


@dataclass
class MujocoRobot(Robot):
    template: Template
    setup: SceneSetup
    seed: int = 0
    fault_rate: float = 0.0
    detector: Detector | None = None
    last_timings: dict[str, float] = field(default_factory=dict)
    scene: dict = field(default_factory=dict)  # the scene dict it was built from: a recording's replay rebuilds it
    # As the symbolic world scores a plan (`skills.misplaced`): a pick only where its object
    # stands, a place only at its target. False: the skills walk there by themselves (the
    # MuJoCo robot before 2026-12-24).
    strict: bool = True

    def __post_init__(self):
        self.rng = random.Random(self.seed)
        self.layout = self.setup.layout
        self.spec = load_robot_spec(self.layout.robot_file)
        self.sim = Sim(self.layout, self.spec, self.setup.placements)
        self.reach = Reachability(self.layout, self.spec)
        self.detector = self.detector or SegmentationDetector(object_geoms(self.sim, base_name))
        self.faults = dict(self.setup.faults)
        self.at, self.holding = self.setup.at, None
        self.unreachable: set[str] = set()  # what the last observation found out of reach
        self.last_seen: dict[str, str | None] = {}  # scene name -> where the last observation saw it
        self.names: dict[str, str] = {}  # the planner's instance names -> the scene's (see observe)
        self.grasp_posture = ""  # how the held object was grasped, and where it sits in the hand
        self.grasp_offset = np.zeros(3)
        # The robot waits for a request in the posture it looks from (`look`): an empty-handed
        # robot takes it before every scan anyway, and `go` tucks the arm before it drives.
        idle = "carry" if self.setup.holding else "look"
        self.sim.place_robot(self.setup.start, self.spec.postures[idle])
        for c in self.setup.open:
            self.sim.set_qpos(self.part_joint(c), self.part(c).open)
        self.sim.hold_posture()
        if self.setup.holding:
            self._put_in_hand(self.setup.holding)
        self.sim.step(0.5)  # let the objects settle on their supports
        # Open the head camera now: its GL context takes about 0.1 s to set up, start-up work
        # that would otherwise land inside the first round's vision time.
        self.sim.head_camera  # noqa: B018

    # --- scene facts -----------------------------------------------------------------------
    def part(self, container: str):
        return self.layout.furniture[container].parts[0]

    def part_joint(self, container: str) -> str:
        return f"{container}_{self.part(container).name}"

    def part_state(self) -> dict[str, float]:
        return {j: self.sim.qpos(j) for j in self.reach.part_joints}

    def is_open(self, container: str) -> bool:
        return self.sim.qpos(self.part_joint(container)) > 0.6 * self.part(container).open

    def locate(self, p) -> str | None:
        """The location whose volume holds a point, the smallest first (a bowl on a counter)."""
        found = []
        for name in self.template.locations:
            piece = self.layout.furniture[name]
            extra = self.sim.qpos(self.part_joint(name)) if piece.type == "drawer" else 0.0
            if piece.contains(p, open_extra=extra):
                found.append((piece.width * piece.depth, name))
        return min(found)[1] if found else None

    def _put_in_hand(self, obj: str) -> None:
        gp, _ = self.sim.frame_pose(self.spec.grasp_frame)
        self.sim.data.qpos[self.sim.model.jnt_qposadr[self.sim.jid(obj)]: ][:3] = gp
        self.sim.hold_posture()
        attach(self.sim, obj)
        self.holding = obj

    # --- the thin robot interface: connect, sense, execute, close ----------------------------
    def connect(self) -> MujocoRobot:
        """The simulation is live once built; a ROS 2 bridge would open its connection here."""
        return self

    def sense(self) -> Observation:
        """Joint state, the head camera's images and what the detector finds in them, as they are now."""
        frame = capture(self.sim, rgb=True)
        joints = {self.sim.model.joint(j).name: float(self.sim.data.qpos[self.sim.model.jnt_qposadr[j]])
                  for j in range(self.sim.model.njnt) if self.sim.model.jnt_type[j] in (2, 3)}  # slide, hinge
        return Observation(joints, frame.rgb, frame.depth, self.detector.detect(frame))

    # --- the Robot protocol ----------------------------------------------------------------
    def robot_state(self) -> C.RobotState:
        return C.RobotState(self.at, self.shown(self.holding) if self.holding else None,
                            tuple(c for c in self.template.containers if self.is_open(c)))

    def look(self, views=SCAN, pipelined: bool = True) -> dict[str, Detection]:
        """Scan with the head; keep each instance's best view. `pipelined=False` reads each
        frame before the head moves on: the same frames, slower (the peer in bench/world.py)."""
        best: dict[str, Detection] = {}
        if self.holding is None:  # torso up (it follows the arm lift) to see over a high shelf, arm down
            drive(self.sim, dict(self.spec.postures["look"]))
        # Pipelined: a view's frame rasterises while the head moves on to the next one and the
        # previous frame is searched (the same frames, searched in the same order).
        pending = None
        for pan, tilt in views:
            drive(self.sim, {"head_pan_joint": pan, "head_tilt_joint": tilt}, speed=3.0, settle=0.1)
            frame = pending() if pending else None
            pending = start_capture(self.sim)
            if not pipelined:
                frame, pending = pending(), None
            self._keep_best(best, frame)
        drive(self.sim, {"head_pan_joint": 0.0, "head_tilt_joint": -0.4}, speed=3.0, settle=0.1)
        self._keep_best(best, pending() if pending else None)
        return best

    def look_around(self) -> dict[str, Detection]:
        """A round's first look: the head scan, and where furniture that can hold objects lies
        outside it (behind the robot at the person's spot, say), the same scan with the base
        turned a quarter or half round towards it, then back: what a person standing there
        would see by turning round."""
        best = self.look()
        x, y, yaw = self.sim.base_pose()
        steps = self._quarter_turns(yaw, self._blind_turns(x, y, yaw))
        for offset, look in steps:
            drive(self.sim, {self.spec.base_joints[2]: yaw + offset})
            for name, d in (self.look() if look else {}).items():
                if name not in best or d.pixels > best[name].pixels:
                    best[name] = d
        return best

    def _quarter_turns(self, yaw: float, turns: list[float]) -> list[tuple[float, bool]]:
        """Quarter turns one way round to each heading to look from, and back the same way (the
        base's yaw joint has limits, and a half turn has no short way): (offset, look there)."""
        if not turns:
            return []
        options = []
        for way in (1, -1):
            stops = {round(way * t / (math.pi / 2)) % 4 for t in turns}
            k = max(stops)
            if abs(yaw + way * k * math.pi / 2) < YAW_LIMIT:
                options.append((k, way, stops))
        k, way, stops = min(options)
        there = [(way * i * math.pi / 2, i in stops) for i in range(1, k + 1)]
        return there + [(way * i * math.pi / 2, False) for i in range(k - 1, -1, -1)]

    def _blind_turns(self, x: float, y: float, yaw: float) -> list[float]:
        turns = set()
        for name, loc in self.template.locations.items():
            if loc.kind not in ("surface", "container"):
                continue
            fx, fy, _ = self.layout.furniture[name].pose
            bearing = wrap(math.atan2(fy - y, fx - x) - yaw)
            if abs(bearing) > COVER:
                quarter = round(bearing / (math.pi / 2))
                turns.add(math.pi if abs(quarter) == 2 else quarter * math.pi / 2)
        return sorted(turns)

    def _keep_best(self, best: dict[str, Detection], frame: Frame | None) -> None:
        for d in self.detector.detect(frame) if frame else ():
            if d.instance != self.holding and (d.instance not in best or d.pixels > best[d.instance].pixels):
                best[d.instance] = d

    def observe(self, mentions):
        t0 = time.perf_counter()
        seen = {n: d for n, d in self.look_around().items() if self.locate(d.position)}
        t1 = time.perf_counter()
        self._name_instances(seen)
        sightings, feasibility = [], []
        for name, is_category in mentions:
            found = sorted((d for d in seen.values() if self._matches(d.label, name, is_category)),
                           key=lambda d: -self._lateral(d.position))  # left to right
            sides = SIDES.get(len(found), ("",) * len(found)) if not is_category else ()
            instances = [C.Instance(self.shown(d.instance), self.locate(d.position), (sides[k] or None) if sides
                                    else None) for k, d in enumerate(found)]
            if self.holding and self._matches(base_name(self.holding), name, is_category):
                instances.insert(0, C.Instance(self.shown(self.holding), HAND))
            sightings.append(C.Sighting(name, tuple(instances), is_category))
            if not instances:
                feasibility.append((name, None))
            feasibility += [(i.name, True if i.location == HAND else self.can_pick(seen[self.scene_name(i.name)]).ok)
                            for i in instances]
        self.last_timings = {"vision_s": t1 - t0, "feasibility_s": time.perf_counter() - t1}
        self.unreachable = {self.scene_name(n) for n, ok in feasibility if ok is False}
        self.last_seen = {n: self.locate(d.position) for n, d in seen.items()}
        return tuple(sightings), tuple(dict.fromkeys(feasibility))

    def _name_instances(self, seen: dict[str, Detection]) -> None:
        """Perception names what it sees, as the training data does: one apple is `apple`, two are
        `apple_1` and `apple_2` from left to right. Execution maps the names back to the scene's."""
        groups: dict[str, list[str]] = {}
        for d in sorted(seen.values(), key=lambda d: -self._lateral(d.position)):
            groups.setdefault(d.label, []).append(d.instance)
        if self.holding:
            groups.setdefault(base_name(self.holding), []).insert(0, self.holding)
        self.names = {}
        for label, members in groups.items():
            for k, scene in enumerate(members, 1):
                self.names[label if len(members) == 1 else f"{label}_{k}"] = scene

    def shown(self, scene: str) -> str:
        """The name the planner sees for a scene object."""
        return next((n for n, s in self.names.items() if s == scene), scene)

    def scene_name(self, name: str) -> str:
        return self.names.get(name, name)

    def _matches(self, label: str, name: str, is_category: bool) -> bool:
        return self.template.objects[label].is_a(name) if is_category else label == name

    def _lateral(self, p) -> float:
        return lateral(self.sim.base_pose(), p)

    def can_pick(self, d: Detection) -> Reach:
        where = self.locate(d.position)
        if where is None:  # on the floor, say, after a drop: no support surface to plan against
            return Reach(False, "it is not on any known location")
        piece = self.layout.furniture[where]
        target, down = grasp_target(piece, d.position)
        reach = self.reach.query(target, piece.stand_pose()[2], self.part_state(), down, piece)
        x, y, _ = self.sim.base_pose()
        here = math.atan2(target[1] - y, target[0] - x)  # facing it from where the robot stands
        if reach.ok or abs(math.remainder(here - piece.stand_pose()[2], 2 * math.pi)) < 1.0:
            return reach
        # From the side it stands at (the search looked from an end of the table, say): a screen
        # that blocks every approach from the front may leave that one free.
        side = self.reach.query(target, here, self.part_state(), down, piece)
        return side if side.ok else reach

    def execute(self, action: C.Action) -> SkillResult:
        kinds = self.template.skills.get(action.skill, ())
        args = tuple(self.scene_name(a) if k == "object" else a for k, a in zip(kinds, action.args, strict=False))
        for kind, arg in zip(kinds, args, strict=False):  # never act on what is not in the scene
            if kind == "object" and arg not in self.sim.objects:
                return SkillResult(False, f"there is no {arg} here", "precondition")
        registered = MOTIONS[action.skill]
        if action.skill in self.faults and not registered.physical_faults:
            return SkillResult(False, self.faults.pop(action.skill), "injected")
        call = C.Action(action.skill, args)
        reason = self._misplaced(call) if self.strict else None
        if reason:
            return SkillResult(False, reason, "precondition")
        result = registered.run(self, *args)
        if result.ok:
            self.at = self._stands_after(call)
        return result

    def _stands_after(self, call: C.Action) -> str | None:
        """Where the skill's definition leaves the robot: an open at the container, and a search
        at what it found (it may have seen the apple on the table from beside the shelf; its
        pick then walks the rest, as the symbolic world's search does)."""
        if SKILLS[call.skill].reveals == "object" and call.args[0] in self.sim.objects:
            return self.locate(self.sim.body_pos(call.args[0])) or self.at
        return after(Hand(self.holding, frozenset(), self.at), call).at or self.at

    def _misplaced(self, call: C.Action) -> str | None:
        where = None
        if SKILLS[call.skill].grasps and call.args[0] in self.sim.objects:
            where = self.locate(self.sim.body_pos(call.args[0]))
        return misplaced(call, self.at, where)

    def move_object(self, obj: str, to: str) -> MujocoRobot:
        """The person helps: they put the object on a free spot of `to`."""
        others = [p for n, p in self.sim.objects.items() if n != obj]
        p = find_spot(self.template, self.layout.furniture[to], obj, others, self.rng, back=False)
        adr, dof = self.sim.model.jnt_qposadr[self.sim.jid(obj)], self.sim.model.jnt_dofadr[self.sim.jid(obj)]
        self.sim.data.qpos[adr:adr + 3] = p.pos
        self.sim.data.qvel[dof:dof + 6] = 0.0
        self.sim.step(0.3)
        return self

    def symbolic_state(self, shown: bool = False) -> WorldState:
        """The physics read back as a symbolic state: where each object is, what is held and closed,
        and what placo last found out of reach; the scorer checks goals against it. `shown` names
        the objects as the planner saw them (apple_1 is the left one of two)."""
        name = self.shown if shown else (lambda n: n)
        objects = {name(n): HAND if n == self.holding else self.locate(self.sim.body_pos(n)) or "floor"
                   for n in self.sim.objects}
        closed = frozenset(c for c in self.template.containers if not self.is_open(c))
        holding = name(self.holding) if self.holding else None
        return WorldState(self.at, holding, objects, closed, frozenset(name(n) for n in self.unreachable))

    # --- watching ----------------------------------------------------------------------------
    def start_recording(self, folder: Path, every_s: float = 0.5) -> None:
        self.record_dir = folder  # checked by the caller (`runtime.outputs.prepare_output`); written at the end
        self.sim.record_every = max(1, round(every_s / self.sim.model.opt.timestep))

    def open_viewer(self) -> None:
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise UserInputError("--viewer needs a display (DISPLAY is not set); use --record DIR instead")
        import mujoco.viewer

        self.sim.viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)

    def finish(self) -> list[str]:
        """Write the recording, if any; returns lines to print."""
        if not getattr(self, "record_dir", None) or not self.sim.frames:
            return []
        from inteliplan.runtime.sim.video import write_recording

        return write_recording(self.sim.frames, self.record_dir)

    def where(self, obj: str) -> str | None:
        return HAND if self.holding == obj else self.locate(self.sim.body_pos(obj))

    def placements(self) -> dict[str, str | None]:
        return {n: self.where(n) for n in self.sim.objects}

    def close(self) -> None:
        self.sim.close()


def load_mujoco_scene(path: Path, template: Template, seed: int = 0) -> MujocoRobot:
    return mujoco_robot(read_scene(path, template), template, seed, str(path))


def mujoco_robot(raw: dict, template: Template, seed: int = 0, source: str = "<scene>") -> MujocoRobot:
    """A robot from a scene dict (the scene-file format, checked as the symbolic world checks
    it); `source` names it in errors."""
    check_scene(raw, template, source)
    check_motions(template)
    layout = load_layout(template.folder, tuple(template.locations))
    return MujocoRobot(template, setup_scene(raw, template, layout, source, seed), seed, scene=raw)
