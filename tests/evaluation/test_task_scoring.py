"""Task-file scoring, two ways, with a scripted planner in the symbolic world (no model)."""

import json

from inteliplan.evaluation.reports import percentiles, summarize_tasks, tasks_markdown
from inteliplan.evaluation.scoring import score_task
from inteliplan.evaluation.tasks import load_tasks
from inteliplan.runtime import contract as C
from inteliplan.runtime.planner import PlanResult
from inteliplan.runtime.template import load_template

K = load_template("kitchen")
SODA = {"id": "soda", "family": "noun_synonyms", "instruction": "bring me a soda",
        "start": {"robot": {"at": "home"}, "objects": [{"name": "coke", "at": "far_counter"},
                                                       {"name": "pepsi", "at": "table"}]},
        "goal": {"any_of": [{"at": [["coke", "user"]]}, {"at": [["pepsi", "user"]]}]},
        "guidance": ["any of them is fine"]}


class Scripted:
    """Stands in for the planner: replies in order, each a timed query; no sentence encoder."""

    guesser = None

    def __init__(self, *replies):
        self.template, self.replies = K, list(replies)

    def query(self, inputs, constrained=None, on_text=None):
        text = "<robot>: " + self.replies.pop(0)
        return PlanResult(text, C.parse_reply(text), None, True, {"planner_s": 0.25})


def task(tmp_path, raw=SODA):
    p = tmp_path / "t.jsonl"
    p.write_text(json.dumps(raw) + "\n")
    return load_tasks(p, K)[0]


def test_a_question_is_no_plan_without_a_person_but_the_answer_counts_with_one(tmp_path):
    s = score_task(Scripted("I found coke and pepsi. Which one would you like?",
                            "go(table), pick(pepsi), go(user), place(pepsi, user)"), task(tmp_path), "symbolic")
    assert (s.solo_plan_ok, s.solo_execute_ok) == (False, False)
    assert (s.plan_ok, s.execute_ok) == (True, True)
    assert s.queries_s == [0.25, 0.25] and s.family == "noun_synonyms"


def test_a_first_plan_counts_both_ways(tmp_path):
    s = score_task(Scripted("go(far_counter), pick(coke), go(user), place(coke, user)"), task(tmp_path), "symbolic")
    assert (s.solo_plan_ok, s.solo_execute_ok, s.plan_ok, s.execute_ok) == (True, True, True, True)


def test_a_plan_that_moves_nothing_asked_for_fails(tmp_path):
    s = score_task(Scripted("go(user)"), task(tmp_path), "symbolic")
    assert not (s.solo_plan_ok or s.plan_ok or s.execute_ok)


def test_visits_are_scored_on_execution(tmp_path):
    raw = {**SODA, "id": "v", "instruction": "go to the table and then the far counter",
           "goal": {"visits": ["table", "far_counter"]}}
    assert score_task(Scripted("go(table), go(far_counter)"), task(tmp_path, raw), "symbolic").execute_ok
    s = score_task(Scripted("go(table)"), task(tmp_path, raw), "symbolic")
    assert not s.execute_ok and "did not go to far_counter" in s.why


def test_the_report_has_both_ways_per_family_and_the_latency_figures(tmp_path):
    rows = [score_task(Scripted("I found coke and pepsi. Which one would you like?",
                                "go(table), pick(pepsi), go(user), place(pepsi, user)"), task(tmp_path), "symbolic")]
    summary = summarize_tasks({"ours": rows})
    fam = summary["ours"]["by_family"]["noun_synonyms"]
    assert (fam["solo_plan_ok"], fam["plan_ok"], fam["n"]) == (0.0, 100.0, 1)
    text = tasks_markdown(tmp_path / "t.jsonl", "kitchen", "cmd", "symbolic", "int4", summary, {"ours": rows},
                          {"ours": 1.0})
    assert "| noun_synonyms | 1 | 0 | 0 | 100 | 100 |" in text
    assert "83" in text and "84 / 74" in text
    # the latency row: ours, its two queries, and their p50 / p90 / p99 / max
    q = rows[0].queries_s
    assert len(q) == 2
    assert f"| ours | 2 | {sorted(q)[0]:.2f} | {max(q):.2f} | {max(q):.2f} | {max(q):.2f} |" in text


def test_percentiles_are_nearest_rank():
    q = percentiles([float(i) for i in range(1, 101)])
    assert (q["p50"], q["p90"], q["p99"], q["max"], q["n"]) == (50.0, 90.0, 99.0, 100.0, 100)
    assert percentiles([]) == {}


def test_the_report_lists_a_success_whose_goal_failed(tmp_path):
    """The invariant: no task reports `success` and fails its goal. Here the goal wants the coke
    on the table; the plan brings it to the person, and the episode says success."""
    raw = {**SODA, "id": "wrong", "instruction": "bring me the coke", "goal": {"at": [["coke", "table"]]}}
    bad = score_task(Scripted("go(far_counter), pick(coke), go(user), place(coke, user)"), task(tmp_path, raw),
                     "symbolic")
    good = score_task(Scripted("go(far_counter), pick(coke), go(user), place(coke, user)"), task(tmp_path),
                      "symbolic")
    assert bad.status == "success" and not bad.execute_ok
    summary = summarize_tasks({"ours": [bad, good]})
    assert summary["ours"]["false_success"] == ["wrong"]
    text = tasks_markdown(tmp_path / "t.jsonl", "kitchen", "cmd", "symbolic", "int4", summary,
                          {"ours": [bad, good]}, {"ours": 1.0})
    assert "status is `success` but whose goal failed (must be none): ours 1 (wrong)" in text
    assert summarize_tasks({"ours": [good]})["ours"]["false_success"] == []


def test_under_choose_the_run_without_a_person_is_its_own_and_the_person_is_asked(tmp_path):
    """Without a person the robot takes a soda itself (the planner sees one candidate); with the
    scripted person it asks, and the person's answer decides."""
    class Counting(Scripted):
        def query(self, inputs, constrained=None, on_text=None):
            candidates = [len(s.instances) for s in inputs.vision if s.is_category]
            self.seen.append(candidates)
            return super().query(inputs, constrained, on_text)

    planner = Counting("I found coke and pepsi. Which one would you like?",
                       "go(table), pick(pepsi), go(user), place(pepsi, user)",
                       "go(table), pick(pepsi), go(user), place(pepsi, user)")
    planner.seen = []
    s = score_task(planner, task(tmp_path), "symbolic", ambiguity="choose")
    assert planner.seen == [[2], [2], [1]]  # the person's run asks; the one without a person chose
    assert (s.solo_plan_ok, s.solo_execute_ok, s.plan_ok, s.execute_ok) == (True, True, True, True)
    assert s.solo_status == "success" and len(s.solo_replies) == 1
    summary = summarize_tasks({"ours": [s]}, "choose")
    assert summary["ours"]["ambiguity"] == {"solo": "choose", "person": "ask"}
    assert "without a person `choose`" in tasks_markdown(tmp_path / "t.jsonl", "kitchen", "cmd", "symbolic",
                                                          "int4", summary, {"ours": [s]}, {"ours": 1.0})


def test_a_task_that_raises_fails_alone_and_its_traceback_is_kept(tmp_path):
    """A bug in one scene's skill is that task's failure, with the error named; the run goes on.
    The toolkit's own typed errors (bad input) still stop it."""
    import pytest

    from inteliplan.evaluation.evaluate import _scored
    from inteliplan.runtime.errors import ConfigError

    class Raising(Scripted):
        def __init__(self, error):
            super().__init__()
            self.error = error

        def query(self, inputs, constrained=None, on_text=None):
            raise self.error

    crashes = []
    s = _scored(Raising(ZeroDivisionError("in a skill")), task(tmp_path), "symbolic", "ask", crashes)
    assert s.status == "error: ZeroDivisionError: in a skill" and not (s.plan_ok or s.solo_plan_ok)
    assert len(crashes) == 1 and "Traceback" in crashes[0] and crashes[0].startswith("task soda")
    summary = summarize_tasks({"ours": [s]})
    assert summary["ours"]["errors"] == ["soda"] and summary["ours"]["false_success"] == []
    with pytest.raises(ConfigError):
        _scored(Raising(ConfigError("bad")), task(tmp_path), "symbolic", "ask", [])


def test_a_plan_after_a_failed_one_is_scored_from_the_state_it_planned_in(tmp_path):
    """The reader looks before the first round ("in the bowl": which coke?); that look is no
    round's. The first plan fails half done (a place from where the robot does not stand), and
    the second, from the hand that holds the coke, is scored from there."""
    raw = {**SODA, "id": "p", "instruction": "put the coke in the bowl", "goal": {"at": [["coke", "bowl"]]},
           "guidance": ["put it in the bowl"]}
    s = score_task(Scripted("go(far_counter), pick(coke), go(bowl), place(coke, table)", "place(coke, bowl)"),
                   task(tmp_path, raw), "symbolic")
    assert (s.plan_ok, s.execute_ok) == (True, True) and not s.solo_plan_ok
