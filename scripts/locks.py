"""Read the lock files (requirements/*.txt) and compare them with a venv; standard library only,
since setup.sh runs it in a venv that may not hold the locks yet.

    python scripts/locks.py extra LOCK...    what the running venv holds that no LOCK names
    python scripts/locks.py differs LOCK...  what it holds at another version than LOCK, or unlocked
"""

from __future__ import annotations

import importlib.metadata
import re
import sys
from pathlib import Path

UNLOCKED = {"pip", "inteliplan"}  # the venv's installer and the package itself (editable)


def norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read(path: Path | str) -> dict[str, tuple[str, list[str]]]:
    """{name: (version, [sha256, ...])}; every entry must be `name==version \\` with hash lines."""
    entries: dict[str, tuple[str, list[str]]] = {}
    for n, block in enumerate(re.split(r"\n(?=\S)", Path(path).read_text())):
        line = block.split("\n", 1)[0]
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9._-]+)==(\S+) \\", line)
        if not m:
            raise ValueError(f"{path}: entry {n}: expected `name==version \\`, got {line!r}")
        hashes = re.findall(r"--hash=sha256:([0-9a-f]{64})", block)
        if not hashes:
            raise ValueError(f"{path}: {line}: expected --hash=sha256 lines")
        entries[norm(m[1])] = (m[2], hashes)
    return entries


def installed() -> dict[str, tuple[str, str]]:
    """{normalised name: (name as installed, version)} of the running venv."""
    return {norm(d.metadata["Name"]): (d.metadata["Name"], d.version) for d in importlib.metadata.distributions()}


def main(command: str, *locks: str) -> int:
    locked = {k: v for path in locks for k, (v, _) in read(path).items()}
    have = installed()
    if command == "extra":
        print(" ".join(sorted(name for k, (name, _) in have.items() if k not in locked and k not in UNLOCKED)))
    elif command == "differs":
        for k, (_, version) in sorted(have.items()):
            if k in locked and locked[k] != version:
                print(f"  {k} {version} (lock {locked[k]})")
            elif k not in locked and k not in UNLOCKED:
                print(f"  {k} {version} (not in the lock)")
    else:
        print(f"locks.py: unknown command {command!r}; expected extra or differs", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(*sys.argv[1:]))
