"""The prompt's inputs: what vision, feasibility and the robot's own state say, and the dialogue."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

FIELDS = ("history", "user", "vision", "feasibility", "state")
REPLY_PREFIX = "<robot>: "
MAX_USER_CHARS = 300
IDENT_RE = re.compile(r"[a-z0-9_]+")


# ---------------------------------------------------------------------------------------------
# Prompt inputs
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Instance:
    """One detected instance: `apple_2`, where it stands, and its side relative to the robot."""

    name: str
    location: str
    side: str | None = None  # "left" | "middle" | "right" when there are several


@dataclass(frozen=True)
class Sighting:
    """What vision says about one mentioned object or category."""

    name: str
    instances: tuple[Instance, ...] = ()
    is_category: bool = False


@dataclass(frozen=True)
class RobotState:
    location: str
    holding: str | None = None
    open: tuple[str, ...] = ()  # containers standing open (most rounds: none, and it is not said)


@dataclass(frozen=True)
class Turn:
    """One earlier round: what the person said, what the robot replied, and how execution went."""

    user: str
    robot: str
    result: str | None = None


@dataclass(frozen=True)
class PromptInputs:
    user: str
    vision: tuple[Sighting, ...]
    feasibility: tuple[tuple[str, bool | None], ...]
    state: RobotState
    history: tuple[Turn, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {
            "user": self.user,
            "vision": [
                {"name": s.name, "is_category": s.is_category,
                 "instances": [[i.name, i.location, i.side] for i in s.instances]}
                for s in self.vision
            ],
            "feasibility": [[n, f] for n, f in self.feasibility],
            "state": {"location": self.state.location, "holding": self.state.holding,
                      **({"open": list(self.state.open)} if self.state.open else {})},
            "history": [[t.user, t.robot, t.result] for t in self.history],
        }

    @staticmethod
    def from_dict(d: dict[str, Any]) -> PromptInputs:
        return PromptInputs(
            user=d["user"],
            vision=tuple(
                Sighting(s["name"], tuple(Instance(*i) for i in s["instances"]), s["is_category"])
                for s in d["vision"]
            ),
            feasibility=tuple((n, f) for n, f in d["feasibility"]),
            state=RobotState(d["state"]["location"], d["state"]["holding"],
                             tuple(d["state"].get("open", ()))),
            history=tuple(Turn(*t) for t in d["history"]),
        )
