"""Shared pieces of the end-to-end episodes."""

from inteliplan.runtime.persons import ScriptedPerson
from inteliplan.runtime.symbolic_robot import with_object_moved


class MovingPerson(ScriptedPerson):
    """A scripted person who, before answering, moves the object where the robot can reach it."""

    def __init__(self, robot, obj: str, to: str, replies: list[str]):
        super().__init__(replies)
        self.robot, self.obj, self.to = robot, obj, to

    def guidance(self, robot_says):
        with_object_moved(self.robot, self.obj, self.to)
        return super().guidance(robot_says)
