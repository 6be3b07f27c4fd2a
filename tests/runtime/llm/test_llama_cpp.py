"""The exported adapter where people will run it: llama.cpp on the base GGUF with the LoRA GGUF
that `inteliplan export --gguf` writes, greedy, beside our planner on the same prompts; and the
round's GBNF grammar (runtime/contract/gbnf.py) read by llama.cpp's own parser. bench/llama_peer.py
runs the same on more prompts and times it."""

import json
import subprocess
import sys

import pytest

from bench.llama_peer import llama_reply, load_llama
from inteliplan.runtime import contract as C
from inteliplan.runtime.contract.gbnf import accepts, round_gbnf
from inteliplan.runtime.contract.round import RoundRules
from inteliplan.runtime.llm.adapter import default_adapter_dir
from inteliplan.runtime.llm.loading import default_base_path
from inteliplan.runtime.planner import Planner, PlannerConfig
from inteliplan.runtime.template import load_template

PROMPTS = 3  # per template


@pytest.fixture(scope="module")
def llama(tmp_path_factory):
    lora = tmp_path_factory.mktemp("gguf") / "adapter.gguf"
    subprocess.run([sys.executable, "-m", "inteliplan", "export", str(default_adapter_dir()), "--gguf", str(lora)],
                   check=True, capture_output=True)
    return load_llama(default_base_path(), lora, 2)


@pytest.fixture(scope="module")
def planner():
    # No time budgets: the replies depend on the inputs only, however busy the machine is.
    return Planner.load(load_template("hsr"), cfg=PlannerConfig(detours=0, search_seconds=None, reply_seconds=None))


def first_rounds(dataset, n: int) -> list[C.PromptInputs]:
    lines = sorted((dataset / "eval").glob("*/*.jsonl"))[0].read_text().splitlines()
    return [C.PromptInputs.from_dict(json.loads(x)["meta"]["inputs"]) for x in lines[:n]]


def test_llama_cpp_with_the_exported_adapter_replies_as_ours(llama, planner, dataset):
    template = load_template(json.loads((dataset / "manifest.json").read_text())["template"])
    planner.template, planner._prefix = template, None
    same_plain = same_constrained = kept = 0
    for inputs in first_rounds(dataset, PROMPTS):
        ids = planner.prompt_ids(inputs)
        rules = RoundRules.for_round(inputs, template)
        grammar = round_gbnf(rules)
        ours_plain = planner.query(inputs, constrained=False).text.strip()
        ours = planner.query(inputs, constrained=True).text.strip()
        plain, _ = llama_reply(llama, ids, None)
        constrained, _ = llama_reply(llama, ids, grammar.text())  # llama.cpp parses our GBNF
        reply = C.parse_reply(constrained)
        if isinstance(reply, C.Plan):
            C.validate_plan(reply, rules.vocab)
        assert accepts(grammar, constrained), constrained
        same_plain += plain.strip() == ours_plain
        # Where the greedy reply keeps every rule, both constrained decoders write it. Where our
        # rules turn it away, the grammar, a superset of them (where things stand and repeats
        # further back are left out), may let through a reply ours does not: no comparison.
        if ours == ours_plain:
            kept += 1
            same_constrained += constrained.strip() == ours
    # The same weights and adapter give the same greedy replies; one in a template may differ by
    # a near tie that the two int4 kernels break apart (bench/llama_peer.py: 100% on 80 queries).
    assert same_plain >= PROMPTS - 1 and same_constrained >= kept - 1, (same_plain, same_constrained, kept)
