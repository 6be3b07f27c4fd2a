"""How people ask and how they guide, split into seen and unseen: the language file
`robot_templates/lang/<code>_phrases.json` of the template's language.

Slots: {x} an object or category phrase with its article ("the orange", "something to drink"),
{y} and {z} further objects, {l} a location phrase ("the dining table"), {c} a container phrase,
{d} a direction. Unseen phrasings never reach train.jsonl; the evaluation uses them to measure
generalisation to new wording. Every intent has a wide verb inventory, idioms and release and
disposal verbs included: a narrow one does not carry over to new wording. A new language is a
new file; the file's `notes` say what each inventory is for.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from functools import cache
from typing import Any

from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.language import lang_root

Inventory = tuple[str, ...]


@dataclass(frozen=True)
class Phrases:
    requests: dict[str, dict[str, Inventory]]  # intent -> "seen" | "unseen" -> phrasings
    multi: dict[str, Inventory]  # "seen" | "unseen"
    guidance: dict[str, dict[str, Inventory]]  # kind of guidance -> "seen" | "unseen"
    exec_reasons: dict[str, Inventory]  # skill -> reasons
    wide_requests: dict[str, Inventory]
    errands: dict[str, Inventory]
    errand_joins: Inventory
    context: dict[str, Inventory]  # kind or attribute id -> what the person says
    ask_for_need: Inventory
    source_choice: Inventory
    forged: Inventory
    any_choice: Inventory
    openers: Inventory
    closers: Inventory
    articles: dict[str, str]  # definite, indefinite, indefinite_before (the letters in `before`)

    def definite(self, p: str) -> str:
        return self.articles["definite"].format(p=p)

    def indefinite(self, p: str) -> str:
        form = "indefinite_before" if p[:1] in self.articles["before"] else "indefinite"
        return self.articles[form].format(p=p)


# How deep each inventory nests: 0 a list of phrasings, 1 an object of lists, 2 of objects.
_DEPTH = {"requests": 2, "multi": 1, "guidance": 2, "exec_reasons": 1, "wide_requests": 1, "errands": 1,
          "context": 1}


@cache
def load_phrases(code: str) -> Phrases:
    path = lang_root() / f"{code}_phrases.json"
    if not path.is_file():
        raise TemplateError(str(path), "", f"the phrasings of language {code!r} for datagen")
    try:
        raw: Any = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise TemplateError(str(path), f"line {e.lineno}", f"valid JSON ({e.msg})") from None
    names = [f.name for f in fields(Phrases)]
    unknown = sorted(set(raw) - {*names, "language", "notes"}) if isinstance(raw, dict) else ["(top level)"]
    if unknown:
        raise TemplateError(str(path), unknown[0], f"one of the keys {', '.join(names)}")
    inventories = {n: _inventory(raw.get(n), _DEPTH.get(n, 0), str(path), n) for n in names if n != "articles"}
    return Phrases(**inventories, articles=_articles(raw.get("articles"), str(path)))


def _articles(value: Any, path: str) -> dict[str, str]:
    forms = ("definite", "indefinite", "indefinite_before")
    if not isinstance(value, dict) or not isinstance(value.get("before"), str) or any(
            not isinstance(value.get(k), str) or "{p}" not in value[k] for k in forms):
        raise TemplateError(path, "articles", f"an object of {', '.join(forms)} (each with {{p}}) and before")
    return value


def _inventory(value: Any, depth: int, path: str, key: str) -> Any:
    if depth == 0:
        if not isinstance(value, list) or not value or not all(isinstance(p, str) and p for p in value):
            raise TemplateError(path, key, "a non-empty list of phrasings")
        return tuple(value)
    if not isinstance(value, dict) or not value:
        raise TemplateError(path, key, "an object of phrasing lists")
    return {k: _inventory(v, depth - 1, path, f"{key}.{k}") for k, v in value.items()}
