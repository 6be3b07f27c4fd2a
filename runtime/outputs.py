"""Output folders: a command replaces only what this toolkit wrote, and finds out before it works.

Each folder the toolkit writes holds a `manifest.json` whose `kind` says what it is (a dataset,
an adapter). An existing `--out` is taken only when it is empty, or its manifest is of the
command's kind (or it holds the command's own files, such as a training checkpoint to resume);
otherwise the command refuses with one line naming the folder, and `--force` is for those who
mean it. Writability is checked here, before any work starts.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path

from inteliplan.runtime.errors import InteLiPlanError


class OutputError(InteLiPlanError):
    """An output folder that cannot, or must not, be written."""


def written_by_us(folder: Path, kind: str) -> bool:
    try:
        manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(manifest, dict) and manifest.get("kind") == kind


def prepare_output(out: Path | str, kind: str, force: bool = False, own: tuple[str, ...] = (),
                   flag: str = "--out", also: tuple[str, ...] = ()) -> Path:
    """The absolute folder to write (`--out .` included), after the checks above. `own`: file
    names that mark a folder as this command's even without a manifest yet. A folder of ours
    whose manifest lists its files must hold no others (`also`: the command's own unlisted
    files, such as a card): a user's file put there would be deleted with the folder."""
    out = Path(out).expanduser().resolve()
    recover_swap(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: is a file, not a folder; give a folder for {flag}")
    if out.is_dir() and not force:
        entries = list(out.iterdir())
        ours = written_by_us(out, kind) or any((out / name).exists() for name in own)
        if entries and not ours:
            raise OutputError(f"{out}: the folder holds files this toolkit did not write (no {kind} "
                              f"manifest.json); choose a new or empty folder for {flag}, or pass --force to replace it")
        foreign = unlisted_files(out, also)
        if foreign:
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise OutputError(f"{out}: holds {foreign[0]}{more}, which this toolkit did not write (its manifest "
                              f"does not list them); move them out, choose another folder for {flag}, "
                              "or pass --force to replace the folder")
    check_writable(out if out.is_dir() else out.parent)
    return out


def unlisted_files(folder: Path, also: tuple[str, ...] = ()) -> list[str]:
    """The files under a folder of ours that its manifest's `files` does not list (none where the
    manifest lists no files)."""
    try:
        listed = json.loads((folder / "manifest.json").read_text(encoding="utf-8")).get("files")
    except (OSError, ValueError, AttributeError):
        return []
    if not isinstance(listed, dict | list):
        return []
    known = {*listed, "manifest.json", *also}
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.is_file() and str(p.relative_to(folder)) not in known)


def prepare_output_file(path: Path | str, force: bool, flag: str) -> Path:
    """A file to write (`--json`): not a folder, not an existing file unless `force`, writable."""
    path = Path(path).expanduser().resolve()
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; give a file name for {flag}")
    if path.exists() and not force:
        raise OutputError(f"{path}: exists; choose a new file for {flag}, or pass --force to replace it")
    check_writable(path.parent)
    return path


def write_atomic(path: Path, text: str) -> None:
    """Write beside, then rename: a crash leaves the old file or the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def check_writable(folder: Path) -> None:
    """Create the folder (and its parents) and one temporary file in it, or fail in one line."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f"{folder}: cannot write there ({e.strerror or e})") from None


def _aside(target: Path) -> Path:
    return target.with_name(f".{target.name}.old")


def swap_in(new: Path, target: Path) -> None:
    """Put the folder `new` (written whole beside `target`) in `target`'s place: the old one is
    renamed aside first and removed last, so a crash leaves one of the two whole, and
    `recover_swap` puts the old one back where a crash fell between the two renames. Two
    writers of one output swap one after the other (a lock beside it), so the last one wins
    whole."""
    with _swap_lock(target):
        recover_swap(target)
        if target.exists():
            old = _aside(target)
            shutil.rmtree(old, ignore_errors=True)
            os.replace(target, old)
            os.replace(new, target)
            shutil.rmtree(old)
        else:
            os.replace(new, target)


@contextlib.contextmanager
def _swap_lock(target: Path):
    fd = os.open(target.with_name(f".{target.name}.swap-lock"), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def recover_swap(target: Path) -> None:
    """After a crash inside `swap_in`: the old folder back where the new one never arrived, and a
    leftover aside removed where it did."""
    old = _aside(target)
    if not old.exists():
        return
    if target.exists():
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(old, target)
