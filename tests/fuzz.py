"""Mutated valid JSON files for the loaders' property tests: dropped keys, wrong types, strings for
lists, duplicated entries and keys, truncation and random bytes. A loader may load the result or
raise its typed error; anything else is a bug."""

from __future__ import annotations

import copy
import json

from hypothesis import strategies as st

OPS = ("drop", "set", "dup", "dupkey", "truncate", "bytes")


def mutations(keys):
    """(op, key path, value, cut, noise) over paths made of `keys` (names and list indices)."""
    values = st.one_of(st.none(), st.booleans(), st.integers(), st.text(max_size=8),
                       st.lists(st.text(max_size=4), max_size=2),
                       st.dictionaries(st.text(max_size=4), st.none(), max_size=2))
    return st.tuples(st.sampled_from(OPS), st.lists(st.sampled_from(keys), min_size=1, max_size=3),
                     values, st.integers(0, 400), st.binary(max_size=40))


def mutate(raw, op, path, value, cut, noise) -> str:
    """The JSON text of `raw` with one mutation at `path` (as far as the path exists)."""
    raw = copy.deepcopy(raw)
    node = raw
    for key in path[:-1]:
        nxt = node[key] if isinstance(node, dict) and key in node else (
            node[key] if isinstance(node, list) and isinstance(key, int) and key < len(node) else None)
        if nxt is None or not isinstance(nxt, (dict, list)):
            break
        node = nxt
    key = path[-1]
    if op == "drop" and isinstance(node, dict):
        node.pop(key, None)
    elif op == "set" and (isinstance(node, dict) or isinstance(key, int) and key < len(node)):
        node[key] = value
    elif op == "dup" and isinstance(node, list) and node:
        node.append(node[0])
    text = json.dumps(raw)
    if op == "dupkey" and isinstance(node, dict) and key in node:
        pair = f"{json.dumps(key)}: {json.dumps(node[key])}"
        return text.replace(pair, f"{pair}, {json.dumps(key)}: {json.dumps(value)}", 1)
    if op == "truncate":
        return text[:cut]
    if op == "bytes":
        return text[:cut] + noise.decode("latin-1")
    return text


def json_paths(node, path=()):
    """Every key path in a JSON value, the root (an empty path) first."""
    yield path
    if isinstance(node, dict):
        for k, v in node.items():
            yield from json_paths(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from json_paths(v, (*path, i))
