import json

import pytest

from inteliplan.runtime.outputs import OutputError, prepare_output


def test_a_folder_of_the_users_is_refused_and_kept(tmp_path):
    d = tmp_path / "d"
    (d / "sub").mkdir(parents=True)
    (d / "notes.txt").write_text("x")
    with pytest.raises(OutputError, match=r"d: the folder holds files this toolkit did not write .*--force"):
        prepare_output(d, "inteliplan-dataset")
    assert (d / "notes.txt").read_text() == "x"
    assert prepare_output(d, "inteliplan-dataset", force=True) == d.resolve()


def test_new_empty_and_own_folders_are_taken(tmp_path):
    assert prepare_output(tmp_path / "new" / "deep", "inteliplan-dataset").parent.is_dir()
    (tmp_path / "empty").mkdir()
    assert prepare_output(tmp_path / "empty", "inteliplan-dataset")
    ours = tmp_path / "ours"
    ours.mkdir()
    (ours / "manifest.json").write_text(json.dumps({"kind": "inteliplan-dataset"}))
    assert prepare_output(ours, "inteliplan-dataset")
    with pytest.raises(OutputError):
        prepare_output(ours, "inteliplan-adapter")  # another kind's folder
    (ours / "checkpoint.pt").write_bytes(b"")
    assert prepare_output(ours, "inteliplan-adapter", own=("checkpoint.pt",))


def test_a_file_dot_and_a_read_only_parent(tmp_path, monkeypatch, read_only_dir):
    f = tmp_path / "f"
    f.write_text("keep me")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        prepare_output(f, "inteliplan-dataset")
    assert f.read_text() == "keep me"
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="did not write"):  # `--out .`: the working folder, resolved
        prepare_output(".", "inteliplan-dataset")
    with pytest.raises(OutputError, match="cannot write there"):
        prepare_output(read_only_dir / "out", "inteliplan-dataset")


def test_datagen_cli_refuses_in_one_line_with_rc_2(tmp_path, capsys):
    from inteliplan.cli import main

    d = tmp_path / "d"
    (d / "sub").mkdir(parents=True)
    (d / "notes.txt").write_text("x")
    assert main(["datagen", "--template", "hsr", "--out", str(d), "--size", "4", "--eval-size", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not write" in err[0]
    assert (d / "notes.txt").read_text() == "x" and (d / "sub").is_dir()


@pytest.mark.parametrize("argv", [
    ["eval", "--tasks", "examples/kitchen_tasks.jsonl", "--template", "kitchen", "--out", "{d}"],
    ["export", "runtime/adapters/default", "--merged", "{d}"],
    ["export", "runtime/adapters/default", "--gguf", "{d}"],
    ["export", "runtime/adapters/default", "--gguf", "{d}/notes.txt"],
])
def test_eval_and_export_refuse_what_they_did_not_write(tmp_path, capsys, argv):
    """Before any model loads: a folder of the user's (an earlier sharded export, notes), a
    folder given as the GGUF file, an existing file."""
    from inteliplan.cli import main

    d = tmp_path / "d"
    d.mkdir()
    (d / "notes.txt").write_text("x")
    (d / "model.safetensors.index.json").write_text("{}")
    assert main([a.replace("{d}", str(d)) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(d) in err[0], err
    assert sorted(p.name for p in d.iterdir()) == ["model.safetensors.index.json", "notes.txt"]
