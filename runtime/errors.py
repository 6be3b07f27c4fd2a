"""Typed errors. Each says where (file, line, key or position) and what was expected."""

from __future__ import annotations


class InteLiPlanError(Exception):
    """Base of every error this toolkit raises on purpose."""


def one_line(text: str) -> str:
    """The text with its unprintable characters escaped: a key or value read from a bad file
    ("categories.fruit\\n") keeps an error on one line."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


class TemplateError(InteLiPlanError):
    def __init__(self, file: str, key: str, expected: str):
        self.file, self.key, self.expected = file, key, expected
        where = f"{file}: {key}" if key else file
        super().__init__(one_line(f"{where}: expected {expected}"))


class DataError(InteLiPlanError):
    """A bad line in a JSONL or task file."""

    def __init__(self, file: str, line: int, expected: str):
        self.file, self.line, self.expected = file, line, expected
        super().__init__(one_line(f"{file}:{line}: expected {expected}"))


class ReplyParseError(InteLiPlanError):
    """The robot reply does not follow the action grammar."""

    def __init__(self, text: str, pos: int, expected: str):
        self.text, self.pos, self.expected = text, pos, expected
        shown = text[:pos] + "⟨here⟩" + text[pos:]
        super().__init__(f"reply parse error at {pos}: expected {expected}: {shown!r}")


class PlanValidationError(InteLiPlanError):
    """A parsed plan names a skill, object or location that this scene does not have."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("; ".join(problems))


class UserInputError(InteLiPlanError):
    """The person's text cannot be used (too long, empty)."""


class ModelLoadError(InteLiPlanError):
    """A checkpoint or GGUF file cannot be loaded; the message names the file and tensor."""


class ConfigError(InteLiPlanError):
    """A typed config got a value outside its domain."""


def line_of(file: str, value: object) -> int:
    """The first line of a JSON file that mentions `value` (1-based; 0 when not found), so that
    an error about a parsed value can still point at the line it came from."""
    import json
    from pathlib import Path

    try:
        lines = Path(file).read_text(encoding="utf-8").splitlines()
    except OSError:
        return 0
    needle = json.dumps(value)
    return next((i for i, line in enumerate(lines, 1) if needle in line), 0)


def closest(name: object, known) -> str:
    """`; did you mean 'x'?` for a misspelt name, or nothing."""
    import difflib

    match = difflib.get_close_matches(str(name), list(known), n=1)
    return f"; did you mean {match[0]!r}?" if match else ""
