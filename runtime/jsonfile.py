"""JSON as this toolkit's files read it: a key given twice is an error, never "the last one wins".

`json.loads` keeps the last of two equal keys without a word, so `{"at": "shelf", "at": "table"}`
silently puts the object on the table; every loader of a user's file reads through `loads`.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from inteliplan.runtime.errors import DataError


class DuplicateKeyError(ValueError):
    """An object of the file gives `key` twice; `line` is where the second one stands (1-based,
    0 when it cannot be told)."""

    def __init__(self, key: str, line: int):
        self.key, self.line = key, line
        super().__init__(f"the key {key!r} once per object, not twice")


def loads(text: str) -> Any:
    """`json.loads`, but a duplicate key raises DuplicateKeyError (json.JSONDecodeError as before)."""

    def pairs(items: list[tuple[str, Any]]) -> dict:
        out: dict = {}
        for key, value in items:
            if key in out:
                raise DuplicateKeyError(key, _line_of_repeat(text, key, value))
            out[key] = value
        return out

    return json.loads(text, object_pairs_hook=pairs)


def read_jsonl(path: Path, kind: str) -> list[tuple[int, Any]]:
    """Each non-blank line of a JSONL file, parsed by `loads`, with its line number. A file that
    cannot be read (`kind` names what it should be), is not UTF-8, or has a line that is not
    JSON or gives a key twice is a DataError naming the line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise DataError(str(path), 0, f"UTF-8 text ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise DataError(str(path), 0, f"a readable {kind} ({e.strerror or e})") from None
    rows = []
    for n, line in enumerate(text.split("\n"), 1):  # not splitlines: U+2028 may stand inside a string
        if not line.strip():
            continue
        try:
            rows.append((n, loads(line)))
        except json.JSONDecodeError as e:
            raise DataError(str(path), n, f"one JSON object per line ({e.msg})") from None
        except DuplicateKeyError as e:
            raise DataError(str(path), n, str(e)) from None
    return rows


def _line_of_repeat(text: str, key: str, value: Any) -> int:
    """The line of the later of two `"key": value` pairs: the first spelling of the key whose value
    text matches, after another spelling of it (a scalar value's text is known; else the second)."""
    starts = [m for m in re.finditer(rf'"{re.escape(key)}"\s*:\s*', text)]
    if len(starts) < 2:
        return 0
    shown = json.dumps(value) if not isinstance(value, dict | list) else None
    later = next((m for m in starts[1:] if shown is None or text.startswith(shown, m.end())), starts[1])
    return text.count("\n", 0, later.start()) + 1
