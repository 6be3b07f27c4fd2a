"""Output folders: a command replaces only what this toolkit wrote, and finds out before it works.

Each folder the toolkit writes holds a `manifest.json` whose `kind` says what it is (a dataset,
an adapter). An existing `--out` is taken only when it is empty, or its manifest is of the
command's kind (or it holds the command's own files, such as a training checkpoint to resume);
otherwise the command refuses with one line naming the folder, and `--force` is for those who
mean it. Writability is checked here, before any work starts.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from runtime.errors import InteLiPlanError


class OutputError(InteLiPlanError):
    """An output folder that cannot, or must not, be written."""


def written_by_us(folder: Path, kind: str) -> bool:
    try:
        manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(manifest, dict) and manifest.get("kind") == kind


def prepare_output(out: Path | str, kind: str, force: bool = False, own: tuple[str, ...] = ()) -> Path:
    """The absolute folder to write (`--out .` included), after the checks above. `own`: file
    names that mark a folder as this command's even without a manifest yet."""
    out = Path(out).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: is a file, not a folder; give a folder for --out")
    if out.is_dir() and not force:
        entries = list(out.iterdir())
        ours = written_by_us(out, kind) or any((out / name).exists() for name in own)
        if entries and not ours:
            raise OutputError(f"{out}: the folder holds files this toolkit did not write (no {kind} "
                              "manifest.json); choose a new or empty folder, or pass --force to replace it")
    check_writable(out if out.is_dir() else out.parent)
    return out


def check_writable(folder: Path) -> None:
    """Create the folder (and its parents) and one temporary file in it, or fail in one line."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f"{folder}: cannot write there ({e.strerror or e})") from None


def swap_in(new: Path, target: Path) -> None:
    """Put the folder `new` (written whole beside `target`) in `target`'s place: the old one is
    renamed aside first and removed last, so a crash leaves one of the two whole."""
    if target.exists():
        old = target.with_name(f".{target.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(target, old)
        os.replace(new, target)
        shutil.rmtree(old)
    else:
        os.replace(new, target)
