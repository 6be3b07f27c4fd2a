"""The hostile-user probes, one test each: every bad input or output ends in one line naming the
file or flag (exit status 2), before any work, and nothing of the user's is lost or claimed."""

import hashlib
import json
import shutil

import pytest

from inteliplan.cli import main
from inteliplan.runtime.llm.adapter import default_adapter_dir
from inteliplan.runtime.template import templates_root


def one_line_error(capsys, *args) -> str:
    assert main(list(args)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def copied_template(tmp_path, name="hsr"):
    folder = tmp_path / name
    shutil.copytree(templates_root() / name, folder)
    return folder


# --- outputs: refused before the work, and named by their own flag ---------------------------
def test_plan_json_refuses_an_existing_file_without_force(tmp_path, capsys):
    mine = tmp_path / "trace.json"
    mine.write_text("mine")
    err = one_line_error(capsys, "plan", "bring me the apple", "--world", "symbolic", "--json", str(mine))
    assert "exists" in err and "--force" in err and mine.read_text() == "mine"


def test_plan_record_refuses_a_file_the_symbolic_world_and_a_read_only_folder(tmp_path, capsys, read_only_dir):
    f = tmp_path / "f"
    f.write_text("mine")
    assert "give a folder for --record" in one_line_error(capsys, "plan", "x", "--record", str(f))
    assert f.read_text() == "mine"
    err = one_line_error(capsys, "plan", "x", "--world", "symbolic", "--record", str(tmp_path / "r"))
    assert "--record records the MuJoCo world" in err
    assert "cannot write there" in one_line_error(capsys, "plan", "x", "--record", str(read_only_dir / "r"))


def test_plan_lerobot_names_its_own_flag_and_plan_has_the_force_it_offers(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("mine")
    assert "give a folder for --lerobot" in one_line_error(capsys, "plan", "x", "--lerobot", str(f))
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "notes.txt").write_text("mine")
    err = one_line_error(capsys, "plan", "x", "--lerobot", str(tmp_path / "d"))
    assert "--force" in err and (tmp_path / "d" / "notes.txt").read_text() == "mine"
    import argparse

    from inteliplan.runtime.plan_cli import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    assert p.parse_args(["x", "--force"]).force


def test_a_recording_is_replaced_whole_and_only_when_ours(tmp_path):
    import numpy as np

    from inteliplan.runtime.outputs import OutputError, prepare_output
    from inteliplan.runtime.sim.video import KIND, write_recording

    out = tmp_path / "rec"
    frame = np.zeros((8, 8, 3), np.uint8)
    write_recording([frame] * 9, prepare_output(out, KIND))
    write_recording([frame] * 3, prepare_output(out, KIND))
    assert sorted(p.name for p in out.glob("frame_*.png")) == [f"frame_{i:05d}.png" for i in range(3)]
    assert json.loads((out / "manifest.json").read_text())["frames"] == 3
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="notes.txt, which this toolkit did not write"):
        prepare_output(out, KIND)


def test_datagen_keeps_a_file_the_user_put_into_its_output(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["datagen", "--template", "hsr", "--out", str(out), "--size", "4", "--eval-size", "1"]) == 0
    capsys.readouterr()
    (out / "eval" / "my_notes.txt").write_text("mine")
    err = one_line_error(capsys, "datagen", "--template", "hsr", "--out", str(out), "--size", "4", "--eval-size", "1")
    assert "eval/my_notes.txt" in err and (out / "eval" / "my_notes.txt").read_text() == "mine"


# --- template and model files: one line, not a traceback -------------------------------------
def test_a_robot_json_naming_a_missing_urdf(tmp_path, capsys):
    folder = copied_template(tmp_path)
    raw = json.loads((folder / "robot.json").read_text())
    (folder / "robot.json").write_text(json.dumps({**raw, "urdf": "missing.urdf"}))
    err = one_line_error(capsys, "plan", "bring me the apple", "--template", str(folder))
    assert "robot.json" in err and "urdf" in err and "missing.urdf" in err


@pytest.mark.parametrize("value", [-0.5, "NaN", 1e300])
def test_a_furniture_size_out_of_range_names_world_json_and_the_key(tmp_path, capsys, value):
    folder = copied_template(tmp_path)
    text = (folder / "world.json").read_text()
    raw = json.loads(text)
    name = next(iter(raw["furniture"]))
    raw["furniture"][name]["size"][0] = float(value) if value == "NaN" else value
    (folder / "world.json").write_text(json.dumps(raw))
    err = one_line_error(capsys, "plan", "bring me the apple", "--template", str(folder))
    assert "world.json" in err and f"furniture.{name}.size" in err and "scenes/" not in err


@pytest.mark.parametrize("seed", ['"abc"', "1e400", "true", "-1"])
def test_the_scene_seed_is_a_whole_number(tmp_path, capsys, seed):
    scene = tmp_path / "s.json"
    scene.write_text('{"objects": [{"name": "apple", "at": "dining_table"}], "seed": ' + seed + "}")
    err = one_line_error(capsys, "plan", "bring me the apple", "--world", "symbolic", "--scene", str(scene))
    assert "s.json" in err and "seed" in err


@pytest.mark.parametrize("damage", ["header", "cut"])
def test_a_damaged_adapter_whose_manifest_hash_matches(tmp_path, capsys, damage):
    folder = tmp_path / "adapter"
    shutil.copytree(default_adapter_dir(), folder)
    weights = folder / "adapter_model.safetensors"
    data = bytearray(weights.read_bytes())
    data = data[:8] + b"\x00" * 64 + data[72:] if damage == "header" else data[:len(data) // 2]
    weights.write_bytes(bytes(data))
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"]["adapter_model.safetensors"] = hashlib.sha256(bytes(data)).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(manifest))
    err = one_line_error(capsys, "plan", "bring me the apple", "--world", "symbolic", "--adapter", str(folder))
    assert "adapter_model.safetensors" in err and "safetensors" in err


def test_episodes_on_a_folder_cut_before_its_first_episode(tmp_path, capsys):
    """What a Ctrl-C during the first `--lerobot` episode leaves (the checked, empty folder, or
    an unfinished dataset of an older version): one line, not lerobot's traceback."""
    (tmp_path / "empty").mkdir()
    assert "no recorded episodes" in one_line_error(capsys, "episodes", str(tmp_path / "empty"))
    cut = tmp_path / "cut"
    (cut / "meta").mkdir(parents=True)
    (cut / "manifest.json").write_text(json.dumps({"kind": "lerobot-episodes", "repo_id": "inteliplan/episodes"}))
    (cut / "meta" / "info.json").write_text("{}")
    pytest.importorskip("lerobot")
    assert "does not read back" in one_line_error(capsys, "episodes", str(cut))


def test_export_merged_names_its_own_flag(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("mine")
    err = one_line_error(capsys, "export", str(default_adapter_dir()), "--merged", str(f))
    assert "give a folder for --merged" in err and f.read_text() == "mine"
