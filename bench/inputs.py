"""What a benchmark reads, made or named when it is missing (a fresh clone has no out/), and
one line, not a traceback, for an input it cannot use."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

DATA_ROOT = Path("out/data")  # where the README's datagen commands write


def dataset(path: Path | str, script: str) -> Path:
    """A datagen folder; the README's default ones (out/data/<template>) are made when missing."""
    from inteliplan.datagen.generate import DatagenConfig, generate
    from inteliplan.runtime.template import available_templates

    path = Path(path)
    if (path / "manifest.json").is_file():
        return path
    command = f"inteliplan datagen --template {path.name} --out {path}"
    if path.parent != DATA_ROOT or path.name not in available_templates():
        raise SystemExit(f"{script}: {path}: no dataset there (manifest.json); make one with: "
                         f"inteliplan datagen --template NAME --out {path}")
    print(f"{script}: {path} is missing; making it as `{command}` does", file=sys.stderr)
    generate(DatagenConfig(path.name, path))
    return path


def exit_code(main: Callable[[], int | None], script: str) -> int:
    """`main`, with the toolkit's typed errors and a missing file said in one line (exit 2)."""
    from inteliplan.runtime.errors import InteLiPlanError

    try:
        return int(main() or 0)
    except InteLiPlanError as e:
        print(f"{script}: error: {e}", file=sys.stderr)
    except FileNotFoundError as e:
        print(f"{script}: error: {e.filename}: no such file", file=sys.stderr)
    return 2
