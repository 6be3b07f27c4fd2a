"""What an episode writes down: each round's inputs, reply, results and timings, and the
brackets it gives a recorder around each plan it executes."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Protocol

from inteliplan.runtime import contract as C
from inteliplan.runtime.robot_interface import Robot


@dataclass
class RoundTrace:
    index: int
    user: str
    prompt_fields: dict
    raw_reply: str
    reply_kind: str
    actions: list[str]
    results: list[dict]
    timings: dict
    alternatives: list = field(default_factory=list)  # [reply, log-probability] of each kind
    # Under the `choose` policy, the candidate the robot took for each undecided kind (runtime.choice).
    choices: list = field(default_factory=list)
    # Who planned the round: the planner, or the runtime itself (it opens a closed container to
    # look for a thing it sees nowhere, `runtime.episode`).
    planned_by: str = "planner"


@dataclass
class Episode:
    request: str
    # success | partial: <what is left> | done (the plan ran, but moved nothing the request
    # named) | stopped | needs_guidance | round_limit | timeout | planner_failure | refused
    status: str = "running"
    rounds: list[RoundTrace] = field(default_factory=list)
    reading: dict = field(default_factory=dict)  # how the reader read the request (`Request.to_dict`)
    guided: int = 0  # the person's answers the episode went on with
    alone: int | None = None  # the rounds planned before the person's first answer; None: no answer

    def to_dict(self) -> dict:
        return {"request": self.request, "status": self.status, "reading": self.reading, "guided": self.guided,
                "alone": self.alone,
                "rounds": [asdict(r) for r in self.rounds]}


class RoundRecorder(Protocol):
    """Brackets each plan the robot executes: runtime/sim/dataset.py records them as LeRobot
    episodes (the request as the task, the action being run as the step)."""

    def start_round(self, robot: Robot, task: str, round_index: int, steps: list[str]) -> None: ...

    def step(self, index: int) -> None: ...

    def end_round(self, outcome: str, reason: str = "", dialogue: list[str] | None = None) -> None: ...


def recorded_task(request: str, history: list[C.Turn], user: str) -> str:
    """A recorded episode's task: the request and the person's guidance since, which led to this
    round's plan ("bring me an orange. it's in the cupboard"); a policy learns from both."""
    text = request.strip()
    for said in [t.user for t in history[1:]] + ([user] if history else []):
        text += (" " if text[-1:] in ".!?" else ". ") + said
    return text


def end_recording(recorder: RoundRecorder, trace: RoundTrace, outcome: str, history: list[C.Turn]) -> None:
    """The round's outcome for the recorder: success, done, interrupted, or which action failed
    and why; a no-op there where no plan started executing."""
    failed = next((x for x in trace.results if not x["ok"]), None)
    recorder.end_round(failed["action"] + " failed" if failed and outcome == "asked" else outcome,
                       failed["reason"] if failed else "",
                       [f"user: {t.user} | robot: {t.robot}" + (f" | {t.result}" if t.result else "")
                        for t in history])


@dataclass
class Steps:
    """Tells the recorder (if any) when execution starts and which action runs."""

    recorder: RoundRecorder | None
    robot: Robot
    task: str
    round_index: int

    def start(self, steps: list[str]) -> None:
        if self.recorder is not None:
            self.recorder.start_round(self.robot, self.task, self.round_index, steps)

    def step(self, index: int) -> None:
        if self.recorder is not None:
            self.recorder.step(index)
