"""The commands a person runs, end to end, with the real model."""

import json

from inteliplan.cli import main
from inteliplan.runtime import contract as C
from inteliplan.runtime.language import load_language

EN = load_language()


def test_plan_demo_shows_a_failure_and_a_recovery(tmp_path, capsys):
    trace = tmp_path / "trace.json"
    code = main(["plan", "bring me an orange", "--guidance", "it's in the cupboard", "--json", str(trace)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "final status: success" in out
    assert "planner" in out and "vision" in out  # the Table V breakdown per round
    data = json.loads(trace.read_text())
    assert [r["reply_kind"] for r in data["rounds"]] == ["message", "plan"]
    # the trace records how the request was read: one delivery step naming the orange
    assert data["reading"]["mentions"] == [["orange", False]]
    assert [(s["intent"], s["mentions"]) for s in data["reading"]["steps"]] == [("deliver", ["orange"])]
    # scored as eval scores a message: by its failure category and the object it names
    report = C.classify_message(C.parse_reply(data["rounds"][0]["raw_reply"]).text, EN)
    assert report == C.FailureReport("vision", ("orange",)), data["rounds"][0]["raw_reply"]
    assert data["rounds"][1]["results"][-1] == {"action": "place(orange, user)", "ok": True, "reason": ""}


def test_plan_without_guidance_and_without_a_tty_stops(capsys):
    assert main(["plan", "bring me an orange"]) == 1
    assert "final status: needs_guidance" in capsys.readouterr().out


def test_chat_answers(capsys):
    assert main(["chat", "What is the capital of France?", "--max-new-tokens", "16"]) == 0
    assert "Paris" in capsys.readouterr().out


def test_a_reader_that_goes_away_ends_the_job_quietly(monkeypatch, capsys):
    """`inteliplan episodes DIR | head`: the pipe closes mid-print; exit 141 (SIGPIPE's), no traceback."""
    import sys

    import inteliplan.runtime.episodes_cli

    def cut(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", sys.stdout)  # restored after: main points it at /dev/null
    monkeypatch.setattr(inteliplan.runtime.episodes_cli, "run", cut)
    assert main(["episodes", "somewhere"]) == 141
    assert "Traceback" not in capsys.readouterr().err
