"""A second language is files, not code: a language file (`tests/runtime/data/de.json`, a small
German one) and a template whose `skills.json` names it, with words of that language for its
objects. One request then goes through the reader, the rules, the robot's messages and an
episode."""

import json
import shutil
from pathlib import Path

import pytest

from inteliplan.runtime import contract as C
from inteliplan.runtime import language
from inteliplan.runtime.contract.request import read
from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.grounding import unknown_request
from inteliplan.runtime.language import load_language
from inteliplan.runtime.template import load_template, templates_root

DATA = Path(__file__).parent / "data"
WORDS = {"apple": ["apfel", "roter apfel"], "banana": ["banane"], "table": ["tisch"]}


def _edit(path: Path, change) -> None:
    raw = json.loads(path.read_text())
    change(raw)
    path.write_text(json.dumps(raw))


@pytest.fixture
def lang_dir(tmp_path, monkeypatch):
    folder = tmp_path / "lang"
    folder.mkdir()
    shutil.copy(language.lang_root() / "en.json", folder / "en.json")
    monkeypatch.setattr(language, "lang_root", lambda: folder)
    load_language.cache_clear()
    yield folder
    load_language.cache_clear()


@pytest.fixture
def german(tmp_path, lang_dir):
    shutil.copy(DATA / "de.json", lang_dir / "de.json")
    folder = tmp_path / "kitchen_de"
    shutil.copytree(templates_root() / "kitchen", folder)
    _edit(folder / "skills.json", lambda raw: raw.update(language="de"))

    def words(raw):
        for name in ("apple", "banana"):
            raw["objects"][name]["phrases"] += WORDS[name]

    _edit(folder / "objects.json", words)
    _edit(folder / "locations.json", lambda raw: raw["locations"]["table"]["phrases"].extend(WORDS["table"]))
    return load_template(folder)


def test_a_request_in_a_second_language_is_read_by_its_files(german):
    request = read("Bring mir bitte den roten Apfel vom Tisch", german)
    assert german.lang.code == "de"
    assert request.cues.delivery and request.cues.delivery_verb
    assert request.mentions == (("apple", False),)
    assert request.places == ("table",)
    assert read("Wirf die Banane weg", german).cues.disposal
    # The robot speaks the language, and reads its own messages back.
    assert unknown_request("Bring mir das Einhorn", german, None) == german.lang.say(
        "unknown_phrase", phrase="das einhorn")
    inputs = C.PromptInputs("Bring mir die Banane", (C.Sighting("banana", ()),), (),
                            C.RobotState(german.home))
    (question,) = C.reply_messages(inputs, german)
    assert question.startswith("Ich finde banana nicht.")
    assert C.classify_message(question, german.lang) == C.FailureReport("vision", ("banana",))
    assert C.classify_message(question, load_language("en")).category is None  # not an English form


def test_an_episode_in_a_second_language(german):
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.planner import PlanResult
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    class Replies:
        template = german

        def query(self, inputs, constrained=None, on_text=None):
            text = "<robot>: go(table), pick(apple), go(user)"  # the apple is never put down
            return PlanResult(text, C.parse_reply(text), None, True, {"planner_s": 0.0})

    said = []
    robot = SymbolicRobot(german, WorldState("home", None, {"apple": "table"}, frozenset(german.containers)))
    episode = run_episode(Replies(), robot, "Bring mir den Apfel", ScriptedPerson([]), say=said.append)
    assert episode.status.startswith("partial")
    assert any(s.startswith("robot: Ich habe getan, was ich konnte") for s in said), said


def test_a_language_file_missing_a_sentence_says_which(lang_dir):
    raw = json.loads((DATA / "de.json").read_text())
    del raw["messages"]["not_seen"]
    (lang_dir / "de.json").write_text(json.dumps(raw))
    with pytest.raises(TemplateError, match=r"de\.json: messages\.not_seen: expected a sentence with \{obj\}"):
        load_language("de")
    raw["messages"]["not_seen"] = "Ich finde {thing} nicht."
    (lang_dir / "de.json").write_text(json.dumps(raw))
    load_language.cache_clear()
    with pytest.raises(TemplateError, match=r"messages\.not_seen"):
        load_language("de")
