"""The robot interface the planner talks to, and a symbolic implementation of it.

A robot (the MuJoCo HSR, a ROS 2 bridge) implements `Robot`: observe what the mentioned things
look like to its camera and arm, report its own state, and execute one skill. `SymbolicRobot`
implements it over the skills' symbolic preconditions and effects: partial observability comes
from the scene (things inside closed containers or out of view are not seen), and execution
faults can be injected with a seed, so that the planner's failure handling can be exercised.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field, replace
from pathlib import Path

from inteliplan.runtime import contract as C
from inteliplan.runtime.robot_interface import Robot, SkillResult
from inteliplan.runtime.scene_files import read_scene, scene_world
from inteliplan.runtime.skills import SKILLS
from inteliplan.runtime.symbolic_world import HAND, WorldState, observe, step
from inteliplan.runtime.template import Template


@dataclass
class SymbolicRobot(Robot):
    template: Template
    world: WorldState
    out_of_view: set[str] = field(default_factory=set)
    faults: dict[str, str] = field(default_factory=dict)  # skill -> reason, fired once each
    fault_rate: float = 0.0
    seed: int = 0

    def __post_init__(self):
        self.rng = random.Random(self.seed)

    def observe(self, mentions):
        return observe(self.template, self.world, tuple(mentions), frozenset(self.out_of_view))

    def robot_state(self) -> C.RobotState:
        w = self.world
        return C.RobotState(w.robot_at, w.holding, tuple(c for c in self.template.containers if c not in w.closed))

    def move_object(self, obj: str, to: str) -> SymbolicRobot:
        self.world = replace(self.world, objects={**self.world.objects, obj: to},
                             unreachable=self.world.unreachable - {obj})
        self.out_of_view.discard(obj)
        return self

    def where(self, obj: str) -> str | None:
        return self.world.objects.get(obj)

    def placements(self) -> dict[str, str | None]:
        return dict(self.world.objects)

    def execute(self, action: C.Action) -> SkillResult:
        if action.skill in self.faults:
            return SkillResult(False, self.faults.pop(action.skill))
        definition = SKILLS.get(action.skill)
        if definition is None:
            return SkillResult(False, f"unknown skill {action.skill}")
        if definition.grasps and self.rng.random() < self.fault_rate:
            return SkillResult(False, "the grasp slipped")
        if definition.reveals == "object" and action.args[0] in self.out_of_view:
            where = self.world.objects.get(action.args[0])
            if where in self.world.closed:
                return SkillResult(False, "the object was not found")
            self.out_of_view.discard(action.args[0])
            self.world = replace(self.world, robot_at=where)  # it walked there and saw it, as in MuJoCo
        if definition.reveals == "room":
            self.out_of_view.clear()  # turning brings the rest of the room into view
        if definition.grasps and action.args[0] in self.out_of_view:
            return SkillResult(False, "the object is not in view")
        try:
            self.world = step(self.template, self.world, action)
        except Exception as e:  # a precondition the world refuses is an execution failure
            return SkillResult(False, str(e))
        return SkillResult(True)


def load_scene(path: Path, template: Template) -> SymbolicRobot:
    """A scene file (`runtime/scene_files.py` checks it, as for MuJoCo) as the symbolic robot."""
    raw = read_scene(path, template)
    world, hidden = scene_world(raw, template)
    return SymbolicRobot(template, world, set(hidden), dict(raw.get("faults", {})))


def with_object_moved(robot: Robot, obj: str, to: str) -> Robot:
    """The person helps: they put the object somewhere reachable."""
    return robot.move_object(obj, to)


def load_robot(world: str, scene: Path, template: Template, seed: int = 0, record: Path | None = None,
               viewer: bool = False) -> Robot:
    """The robot for `--world`: the MuJoCo HSR (imported only when asked for) or the symbolic one."""
    if world == "symbolic":
        return load_scene(scene, template)
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene

    robot = load_mujoco_scene(scene, template, seed)
    if record:
        robot.start_recording(record)
    if viewer:
        robot.open_viewer()
    return robot


def scene_from_state(state: WorldState, template: Template, hidden=frozenset()) -> dict:
    """The scene-file form of a symbolic state, so that a task's start can be built in MuJoCo."""
    objects = [{"name": o, "at": at, "hidden": o in hidden, "unreachable": o in state.unreachable}
               for o, at in state.objects.items() if at != HAND]
    return {"robot": {"at": state.robot_at, "holding": state.holding}, "objects": objects,
            "open": [c for c in template.containers if c not in state.closed]}
