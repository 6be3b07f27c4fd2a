"""Mutation fuzzing of a whole template folder: one mutation in any one of its files (the JSON
files, the scenes, the URDF), then everything that reads the folder before a run: the template,
the world, the robot, every scene, the URDF as MuJoCo builds it. The outcomes allowed are a
load or the typed one-line error naming the file."""

from __future__ import annotations

import json
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inteliplan.runtime.errors import InteLiPlanError
from inteliplan.runtime.template import load_template, templates_root
from tests.fuzz import json_paths, mutate

TEMPLATE = "hsr"  # the one with a URDF, a robot.json and scenes of its own
FILES = sorted(str(p.relative_to(templates_root() / TEMPLATE)) for p in (templates_root() / TEMPLATE).rglob("*")
               if p.is_file() and p.suffix in (".json", ".urdf"))
VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                   st.text(max_size=6), st.lists(st.integers(-3, 3), max_size=4),
                   st.dictionaries(st.text(max_size=4), st.none(), max_size=2))


def load_everything(folder):
    """What a run reads from a template folder before it plans: all of it."""
    import xml.etree.ElementTree as ET

    from inteliplan.runtime.scene_files import read_scene
    from inteliplan.runtime.sim.build import load_robot_spec, urdf_spec
    from inteliplan.runtime.sim.feasibility import scene_urdf
    from inteliplan.runtime.sim.layout import load_layout

    t = load_template(folder)
    for scene in sorted((folder / "scenes").glob("*.json")):
        read_scene(scene, t)
    layout = load_layout(folder, tuple(t.locations))
    robot = load_robot_spec(layout.robot_file)
    urdf_spec(robot)
    ET.fromstring(scene_urdf(layout, robot)[0])  # the URDF placo reads: the robot plus the furniture
    from inteliplan.runtime.sim.build import build_model

    build_model(layout, robot, [])


def _mutated_json(text: str, data) -> str:
    raw = json.loads(text)
    op = data.draw(st.sampled_from(["drop", "set", "dup", "dupkey", "truncate", "bytes"]))
    whole = op in ("truncate", "bytes")  # of the text, not at a key
    path = [0] if whole else list(data.draw(st.sampled_from([p for p in json_paths(raw) if p])))
    return mutate(raw, op, path, data.draw(VALUES), data.draw(st.integers(0, len(text))),
                  data.draw(st.binary(max_size=24)))


def _mutated_xml(text: str, data) -> str:
    op = data.draw(st.sampled_from(["truncate", "bytes", "attribute", "drop_element"]))
    cut = data.draw(st.integers(0, len(text)))
    if op == "truncate":
        return text[:cut]
    if op == "bytes":
        return text[:cut] + data.draw(st.binary(max_size=24)).decode("latin-1") + text[cut:]
    if op == "attribute":  # a number where MuJoCo and placo read one, replaced by garbage
        quotes = [i for i, c in enumerate(text) if c == '"']
        i = data.draw(st.sampled_from(range(0, len(quotes) - 1, 2)))
        a, b = quotes[i], quotes[i + 1]
        value = data.draw(st.sampled_from(["abc", "nan", "-1e300", "", "0 0", "1 2 3 4 5", "-1"]))
        return text[:a + 1] + value + text[b:]
    start = text.find("<", cut)  # drop one element (to the end of its line)
    end = text.find("\n", start)
    return text if start < 0 or end < 0 else text[:start] + text[end:]


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(st.sampled_from(FILES), st.data())
def test_a_mutated_template_folder_loads_or_gives_the_typed_one_line_error(tmp_path_factory, file, data):
    folder = tmp_path_factory.mktemp("fuzz") / TEMPLATE
    shutil.copytree(templates_root() / TEMPLATE, folder)
    text = (folder / file).read_text(encoding="utf-8")
    mutated = _mutated_xml(text, data) if file.endswith(".urdf") else _mutated_json(text, data)
    (folder / file).write_text(mutated, encoding="utf-8", errors="surrogateescape")
    try:
        load_everything(folder)
    except InteLiPlanError as e:
        assert "\n" not in str(e).strip(), str(e)
        assert str(folder) in str(e) or "lang/" in str(e), str(e)  # it names the file
    shutil.rmtree(folder.parent)


def test_the_fuzzed_files_cover_every_kind():
    assert {"skills.json", "objects.json", "locations.json", "world.json", "robot.json", "hsr.urdf"} <= set(FILES)
    assert any(f.startswith("scenes/") for f in FILES)
    load_everything(templates_root() / TEMPLATE)  # the unmutated folder loads whole


pytest.importorskip("mujoco")
