"""The person in the loop: who answers the robot's questions between rounds."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


class Person(Protocol):
    def guidance(self, robot_says: str) -> str | None:
        """The person's answer to what the robot said; None: they say nothing more."""
        ...


@dataclass
class ScriptedPerson:
    """Answers from a list, in order (task files, tests, `plan --guidance`)."""

    replies: list[str]

    def guidance(self, robot_says: str) -> str | None:
        return self.replies.pop(0) if self.replies else None


class TerminalPerson:
    """Answers typed at the terminal; an empty line or end of input says nothing more."""

    def guidance(self, robot_says: str) -> str | None:
        try:
            return input("you> ").strip() or None
        except EOFError:
            return None
