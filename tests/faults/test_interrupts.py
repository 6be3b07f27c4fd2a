"""Ctrl-C at random points, two writers on one output, a read-only folder and a full disk, for
every command that writes: `datagen`, `train`, `export`, `plan --record`, `plan --lerobot`.
After each, the output is as it was before or complete, a rerun works, and `inteliplan
episodes` reads a recorded folder."""

from __future__ import annotations

import hashlib
import json
import signal
import time
from pathlib import Path

import pytest

from tests.faults.conftest import check_fault, cli, ctrl_c_points, finish, interrupt, one_line, run, snapshot

DATAGEN = ("datagen", "--template", "hsr", "--size", "60", "--eval-size", "3")
PLAN = ("plan", "bring me the mug")  # the default hsr scene: one round, a pick and a delivery


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _manifest(folder: Path) -> dict:
    try:
        return json.loads((folder / "manifest.json").read_text())
    except (OSError, ValueError):
        return {}


# --- what "complete" means for each output ------------------------------------------------
def dataset_complete(folder: Path) -> bool:
    m = _manifest(folder)
    files = m.get("files", {})
    present = {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}
    return (m.get("kind") == "inteliplan-dataset" and bool(files)
            and all((folder / f).is_file() and _sha(folder / f) == h for f, h in files.items())
            and present == {*files, "manifest.json", "dataset_card.md"})


def adapter_complete(folder: Path) -> bool:
    """A manifest whose files match, and a checkpoint (kept for --resume) that loads whole."""
    import torch

    m = _manifest(folder)
    files = m.get("files", {})
    if m.get("kind") != "inteliplan-adapter" or not all(
            (folder / f).is_file() and _sha(folder / f) == h for f, h in files.items()):
        return False
    ckpt = folder / "checkpoint.pt"
    if ckpt.exists():
        try:
            torch.load(ckpt, weights_only=True)
        except Exception:  # noqa: BLE001 - any failure to load is an incomplete checkpoint
            return False
    return True


def merged_complete(folder: Path) -> bool:
    from safetensors.torch import load_file

    m = _manifest(folder)
    if m.get("kind") != "inteliplan-merged" or not all((folder / f).is_file() for f in m.get("files", [])):
        return False
    try:
        load_file(str(folder / "model.safetensors"))
    except Exception:  # noqa: BLE001
        return False
    return True


def recording_complete(folder: Path) -> bool:
    m = _manifest(folder)
    frames = sorted(folder.glob("frame_*.png"))
    return m.get("kind") == "inteliplan-recording" and len(frames) == m.get("frames") and all(
        f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in frames)


def episodes_in(folder: Path) -> int | None:
    """The episodes `inteliplan episodes` reads in the folder (None where it refuses), checked
    against the side file."""
    rc, out, err = run("episodes", str(folder), "--sheet", str(folder.parent / "sheet.png"), "--frames", "1",
                       "--max-episodes", "1")
    if rc != 0:
        return None
    n = int(out.split(" episodes,")[0].split()[-1])
    lines = (folder / "episodes.jsonl").read_text().splitlines()
    return n if len(lines) == n else None


# --- fixtures: a tiny base to train and export quickly ----------------------------------------
@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from inteliplan.datagen.generate import DatagenConfig, generate
    from tests.runtime.llm.conftest import write_tiny_checkpoint

    root = tmp_path_factory.mktemp("tiny")
    write_tiny_checkpoint(root / "base", max_position_embeddings=1024)
    generate(DatagenConfig("hsr", root / "data", seed=1, size=24, eval_size=2))
    return root


def train_args(tiny: Path, out: Path, steps: int = 40) -> tuple[str, ...]:
    return ("train", "--base", str(tiny / "base"), "--data", str(tiny / "data"), "--out", str(out),
            "--max-steps", str(steps), "--save-every", "5", "--eval-every", "1000", "--lora-layers", "2",
            "--max-len", "2048", "--rank", "4", "--alpha", "8", "--batch-size", "4")


# --- Ctrl-C at random points ----------------------------------------------------------------
def _ctrl_c(name: str, args: tuple[str, ...], out: Path, complete, points: int) -> None:
    t0 = time.perf_counter()
    rc, _, err = run(*args)
    assert rc == 0, err[-3000:]
    full_s = time.perf_counter() - t0
    for after in ctrl_c_points(full_s, points):
        before = snapshot(out)
        rc, err = interrupt(args, after)
        assert rc in (0, 1, 2, 130, -2), err[-3000:]  # ended, or stopped (-2: by the SIGINT itself)
        assert "Traceback" not in err, err[-3000:]
        check_fault(f"{name}, Ctrl-C at {after:.1f} s of {full_s:.1f}", before, out, complete)
    rc, _, err = run(*args)  # and a rerun works
    assert rc == 0, err[-3000:]
    assert complete(out)


def test_ctrl_c_in_datagen(tmp_path):
    out = tmp_path / "data"
    _ctrl_c("datagen", (*DATAGEN, "--out", str(out)), out, dataset_complete, points=4)


def test_ctrl_c_in_train(tiny, tmp_path):
    out = tmp_path / "adapter"
    _ctrl_c("train", train_args(tiny, out), out, adapter_complete, points=4)


def test_ctrl_c_in_export(tiny, tmp_path):
    adapter = tmp_path / "adapter"
    assert run(*train_args(tiny, adapter, steps=2))[0] == 0
    out = tmp_path / "merged"
    args = ("export", str(adapter), "--base", str(tiny / "base"), "--merged", str(out))
    _ctrl_c("export --merged", args, out, merged_complete, points=3)


def test_ctrl_c_in_plan_record(tmp_path):
    out = tmp_path / "frames"
    _ctrl_c("plan --record", (*PLAN, "--record", str(out)), out, recording_complete, points=2)


def test_ctrl_c_in_plan_lerobot(tmp_path):
    """A dataset grows by appending: after each cut it holds what it held, or that and more,
    and `inteliplan episodes` reads it."""
    out = tmp_path / "episodes"
    counts = []

    def complete(folder: Path) -> bool:
        n = episodes_in(folder)
        counts.append(n)
        return n is not None and n >= max((c for c in counts[:-1] if c is not None), default=1)

    _ctrl_c("plan --lerobot", (*PLAN, "--lerobot", str(out)), out, complete, points=2)
    assert episodes_in(out) >= 2


# --- two writers ----------------------------------------------------------------------------
def test_two_lerobot_writers_on_one_dataset(tmp_path):
    out = tmp_path / "episodes"
    first = cli(*PLAN, "--lerobot", str(out))
    time.sleep(8)  # the first holds the dataset by now: the second is refused in one line
    second = cli(*PLAN, "--lerobot", str(out))
    (rc2, _, err2), (rc1, _, err1) = finish(second), finish(first)
    assert rc1 == 0, err1[-3000:]
    assert rc2 == 2 and "another run is recording" in one_line(err2)
    check_fault("two plan --lerobot at once", {}, out, lambda f: episodes_in(f) == 1)


def test_two_datagen_writers_on_one_folder(tmp_path):
    out = tmp_path / "data"
    ps = [cli(*DATAGEN, "--out", str(out), "--seed", str(s)) for s in (0, 1)]
    assert [finish(p)[0] for p in ps] == [0, 0]
    check_fault("two datagen at once", {}, out, dataset_complete)  # one of the two, whole


# --- a read-only folder and a full disk -----------------------------------------------------
def test_every_writer_refuses_a_read_only_folder_in_one_line(tiny, tmp_path, read_only_dir):
    adapter = tmp_path / "adapter"
    assert run(*train_args(tiny, adapter, steps=1))[0] == 0
    target = read_only_dir / "out"
    for args in [(*DATAGEN, "--out", str(target)), train_args(tiny, target, steps=1),
                 ("export", str(adapter), "--base", str(tiny / "base"), "--merged", str(target)),
                 ("export", str(adapter), "--base", str(tiny / "base"), "--gguf", str(target / "a.gguf")),
                 (*PLAN, "--record", str(target)), (*PLAN, "--lerobot", str(target)),
                 (*PLAN, "--world", "symbolic", "--json", str(target / "t.json"))]:
        rc, _, err = run(*args)
        assert rc == 2 and "cannot write there" in one_line(err), (args, err[-2000:])
        check_fault(f"read-only: {args[0]}", {}, target, lambda f: False)


def _full(name: str, args: tuple[str, ...], out: Path, complete, limit) -> None:
    """Run into the small disk: it ends complete, or with one line and the output as before."""
    before = snapshot(out)
    rc, _, err = run(*args, limit_fsize=limit)
    if rc == 0:
        check_fault(f"full disk: {name}", before, out, complete)
        return
    assert rc in (1, 2) and ("could not write" in one_line(err) or "no space" in err.lower()), err[-3000:]
    check_fault(f"full disk: {name}", before, out, lambda f: False)


def test_a_full_disk_leaves_the_earlier_output_whole(small_disk):
    disk, limit = small_disk
    out = disk / "data"
    rc, _, err = run(*DATAGEN[:3], "--size", "4", "--eval-size", "1", "--out", str(out), limit_fsize=limit)
    assert rc == 0, err[-2000:]
    _full("datagen", (*DATAGEN[:3], "--size", "3000", "--eval-size", "40", "--out", str(out)), out,
          lambda f: False, limit)  # 3000 samples do not fit: it must fail, and keep the small one
    _full("plan --record", (*PLAN, "--record", str(disk / "frames")), disk / "frames", recording_complete, limit)
    _full("plan --lerobot", (*PLAN, "--lerobot", str(disk / "episodes")), disk / "episodes",
          lambda f: episodes_in(f) == 1, limit)


def test_a_ctrl_c_the_interpreter_would_ignore_still_interrupts(monkeypatch):
    """A SIGINT that lands in a weakref's callback during an import is "ignored" by Python with a
    traceback on stderr (once seen in `test_ctrl_c_in_train`); the program's hook makes it an
    interruption of the main thread instead, and leaves any other such error to Python's."""
    import types

    from inteliplan import cli as program

    seen = []
    monkeypatch.setattr("sys.__unraisablehook__", seen.append)
    other = types.SimpleNamespace(exc_type=ValueError)
    program._interrupt_again(other)
    assert seen == [other]
    # Python's own SIGINT handler, as the program runs with: `interrupt_main` does nothing where
    # something earlier in this process left SIGINT ignored or at the OS default.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            program._interrupt_again(types.SimpleNamespace(exc_type=KeyboardInterrupt))
            time.sleep(5)  # the interruption arrives in the main thread within this
    finally:
        signal.signal(signal.SIGINT, previous)
