"""Typed errors. Each says where (file, line, key or position) and what was expected."""

from __future__ import annotations


class InteLiPlanError(Exception):
    """Base of every error this toolkit raises on purpose."""


class TemplateError(InteLiPlanError):
    def __init__(self, file: str, key: str, expected: str):
        self.file, self.key, self.expected = file, key, expected
        where = f"{file}: {key}" if key else file
        super().__init__(f"{where}: expected {expected}")


class DataError(InteLiPlanError):
    """A bad line in a JSONL or task file."""

    def __init__(self, file: str, line: int, expected: str):
        self.file, self.line, self.expected = file, line, expected
        super().__init__(f"{file}:{line}: expected {expected}")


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
