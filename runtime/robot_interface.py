"""What a robot gives the episode loop: a small abstract base class.

A robot (the MuJoCo HSR, the symbolic world, a ROS 2 bridge) observes what the request mentions,
reports its own state, and executes one skill call at a time. The extras have defaults, so that
callers never probe for them: a robot that times vision and feasibility apart sets
`last_timings`; one whose perception names instances differently from its scene maps them back
in `scene_name`; one that holds resources releases them in `close`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from inteliplan.runtime import contract as C
from inteliplan.runtime.template import Template


@dataclass(frozen=True)
class SkillResult:
    ok: bool
    reason: str = ""
    # A failure's kind, for code that branches on it: not_grasped, slipped, blocked, not_found,
    # unreachable, precondition (the skill could not start: full hand, closed container, ...).
    kind: str = ""
    info: dict = field(default_factory=dict)  # what the skill measured (a search: places, sim_s)


class Robot(ABC):
    template: Template
    last_timings: dict[str, float] | None = None  # vision_s and feasibility_s of the last observe

    @abstractmethod
    def observe(self, mentions: tuple[tuple[str, bool], ...]) -> tuple[tuple[C.Sighting, ...], tuple]: ...

    def glance(self, mentions: tuple[tuple[str, bool], ...]) -> tuple[tuple[C.Sighting, ...], tuple]:
        """What vision sees outside a round: the reader's look before the first round, or into a
        container the robot opened. The same as `observe`; a robot that keeps each round's view
        (the evaluation's, which scores a plan from the state it planned in) tells them apart."""
        return self.observe(mentions)

    @abstractmethod
    def robot_state(self) -> C.RobotState: ...

    @abstractmethod
    def execute(self, action: C.Action) -> SkillResult: ...

    @abstractmethod
    def move_object(self, obj: str, to: str) -> Robot:
        """The person helps: they put the object somewhere (reachable); the robot as it is then."""

    @abstractmethod
    def where(self, obj: str) -> str | None:
        """Where an object really is (a location, the hand, or None where it is not in the scene)."""

    def placements(self) -> dict[str, str | None]:
        """Where each object of the scene is, by its scene name (a location, the hand, or None off
        every location), so that the episode sees a thing the plan knocked off its place. A robot
        that cannot tell returns none, and nothing is checked."""
        return {}

    def scene_name(self, name: str) -> str:
        """The scene's name for an instance perception named `name`."""
        return name

    def finish(self) -> list[str]:
        """Lines to print once the episode is over (a recording's path)."""
        return []

    def close(self) -> None:  # noqa: B027 - most robots hold nothing open; the default is a no-op
        """Release what the robot holds open (a viewer, a simulation)."""
