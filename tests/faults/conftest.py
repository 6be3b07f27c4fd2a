"""Fault injection: run a command in its own process, cut it (Ctrl-C at a random point, a second
writer, a read-only folder, a full disk), and check that its output is as it was before or
complete. Every fault is tallied; the summary at the end of the run gives the count of faults
and of outputs that ended neither way (which a test also fails on)."""

from __future__ import annotations

import hashlib
import os
import random
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RNG = random.Random(20261221)  # the Ctrl-C points: random, and the same on every run


@dataclass
class Tally:
    faults: int = 0
    neither: list[str] = field(default_factory=list)  # outputs neither as before nor complete


TALLY = Tally()


def pytest_terminal_summary(terminalreporter):
    if TALLY.faults:
        terminalreporter.write_line(f"faults injected: {TALLY.faults}; outputs neither as before nor complete: "
                                    f"{len(TALLY.neither)}" + "".join(f"\n  {n}" for n in TALLY.neither))


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under a folder, by its sha256 ({} where there is no folder)."""
    if not folder.is_dir():
        return {}
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def cli(*args: str, env: dict | None = None, limit_fsize: int | None = None) -> subprocess.Popen:
    """`inteliplan ARGS` in a process of its own. `limit_fsize`: a file-size limit in bytes, the
    full disk where no small tmpfs can be mounted (writes past it fail with EFBIG)."""
    def limit():
        if limit_fsize is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_fsize, limit_fsize))

    return subprocess.Popen([sys.executable, "-m", "inteliplan", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1", **(env or {})},
                            preexec_fn=limit)


def finish(p: subprocess.Popen, timeout: float = 600) -> tuple[int, str, str]:
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


def run(*args: str, **kw) -> tuple[int, str, str]:
    return finish(cli(*args, **kw))


def interrupt(args: tuple[str, ...], after_s: float) -> tuple[int, str]:
    """Start the command, send Ctrl-C (SIGINT) after `after_s`, and wait for it to end."""
    p = cli(*args)
    time.sleep(after_s)
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    rc, _, err = finish(p)
    return rc, err


def check_fault(name: str, before: dict[str, str], after_folder: Path, complete: Callable[[Path], bool]) -> None:
    """Tally one fault: the folder must be as `before`, or complete."""
    TALLY.faults += 1
    if snapshot(after_folder) == before or complete(after_folder):
        return
    TALLY.neither.append(f"{name}: {after_folder}")
    pytest.fail(f"{name}: {after_folder} is neither as before nor complete")


def ctrl_c_points(full_s: float, n: int) -> list[float]:
    """`n` random moments in a run that takes `full_s`, from its start-up to just past its end."""
    return sorted(RNG.uniform(0.15, 1.05) * full_s for _ in range(n))


def one_line(err: str) -> str:
    lines = [x for x in err.strip().splitlines() if x.startswith("inteliplan ")]
    assert lines and "Traceback" not in err, err[-3000:]
    return lines[-1]


@pytest.fixture
def small_disk(tmp_path):
    """A folder on a small full-able disk: a 512 KiB tmpfs, or where mounting is not allowed, a
    plain folder and a file-size limit for the command (`cli(limit_fsize=...)`). Yields (folder,
    limit or None)."""
    target = tmp_path / "small-disk"
    target.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(target)],
                             capture_output=True).returncode == 0
    yield target, None if mounted else 256 * 1024
    if mounted:
        subprocess.run(["umount", str(target)], check=False)
