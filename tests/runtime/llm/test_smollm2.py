"""The real default base (SmolLM2-135M-Instruct GGUF) against transformers as the reference."""

import math

import pytest
import torch

from inteliplan.runtime.llm.loading import default_base_path, load_model

TEXT = ("The robot went to the kitchen counter, picked up the red apple and brought it back to the "
        "person sitting on the sofa. Then it asked whether anything else was needed.")
VARIED = [
    "bring me the orange", "go(kitchen_counter), pick(apple), go(user), place(apple, user)",
    "<|im_start|>user\nhello<|im_end|>\n", "Numbers 1234567 and 3.14159!", "  leading spaces\ttabs",
    "naïve café — déjà vu 東京 🍊", "I can't find the rubik's cube; it's not here.", "",
]


@pytest.fixture(scope="module")
def ours():
    return load_model()


@pytest.fixture(scope="module")
def ref():
    transformers = pytest.importorskip("transformers")
    path = default_base_path()
    model = transformers.AutoModelForCausalLM.from_pretrained(
        path.parent, gguf_file=path.name, dtype=torch.float32).eval()
    tok = transformers.AutoTokenizer.from_pretrained(path.parent, gguf_file=path.name)
    return model, tok


def perplexity(logits: torch.Tensor, ids: torch.Tensor) -> float:
    loss = torch.nn.functional.cross_entropy(logits[0, :-1], ids[0, 1:])
    return math.exp(loss.item())


def test_metadata_and_identity(ours):
    from inteliplan.runtime.llm.quant import on_int4_grid

    assert on_int4_grid(ours.model)  # Q4_1: the planner's "auto" weights pack it
    cfg = ours.model.cfg
    assert (cfg.n_layers, cfg.dim, cfg.n_heads, cfg.n_kv_heads, cfg.vocab_size) == (30, 576, 9, 3, 49152)
    assert cfg.tie_embeddings and ours.tokenizer.eos_ids == (2,)
    assert len(ours.identity["sha256"]) == 64 and ours.identity["format"] == "gguf"


def test_tokenizer_ids_identical_to_reference(ours, ref):
    _, tok = ref
    for text in VARIED:
        assert ours.tokenizer.encode(text) == tok.encode(text, add_special_tokens=False), text
        assert ours.tokenizer.decode(ours.tokenizer.encode(text)) == text


def test_top1_and_perplexity_match_reference(ours, ref):
    model, _ = ref
    ids = torch.tensor([ours.tokenizer.encode(TEXT)])
    with torch.no_grad():
        expected = model(ids).logits
        got = ours.model(ids)
    agree = (got.argmax(-1) == expected.argmax(-1)).float().mean().item()
    assert agree == 1.0
    p_ours, p_ref = perplexity(got, ids), perplexity(expected, ids)
    assert abs(p_ours - p_ref) / p_ref < 0.01
    assert p_ours < 60  # a wrong Q/K permutation gives ~10x worse perplexity (measured: 33)


def test_chat_answers_sensibly(ours):
    from inteliplan.runtime.contract import render_chat
    from inteliplan.runtime.llm.generate import SamplingConfig, generate
    prompt = render_chat([{"role": "user", "content": "What is the capital of France?"}],
                         ours.tokenizer.chat_template, add_generation_prompt=True)
    g = generate(ours.model, ours.tokenizer, ours.tokenizer.encode(prompt), SamplingConfig(max_new_tokens=20))
    assert "Paris" in g.text


def test_packed_int4_follows_the_dense_model(ours):
    """The GGUF's projections are Q4_1, so packing them 4-bit again loses almost nothing."""
    from inteliplan.runtime.llm.quant import pack_int4

    packed = load_model()
    pack_int4(packed.model, dense=False)  # the 4-bit kernel on every row
    ids = torch.tensor([ours.tokenizer.encode(TEXT)])
    with torch.no_grad():
        dense, got = ours.model(ids), packed.model(ids)
    agree = (got.argmax(-1) == dense.argmax(-1)).float().mean().item()
    assert agree >= 0.95
    assert abs(perplexity(got, ids) / perplexity(dense, ids) - 1) < 0.02


def test_the_heads_int8_copy_errs_below_a_logit_and_greedy_keeps_the_fp32_token(ours):
    """generate.full_logits reads the head's int8 copy (quant.Int8Head) and computes again the rows
    within EXACT_MARGIN of its best: sound while the copy errs by less than half the margin."""
    from inteliplan.runtime.llm.generate import EXACT_MARGIN, full_logits
    from inteliplan.runtime.llm.quant import Int8Head

    model = ours.model
    ids = torch.tensor([ours.tokenizer.encode(TEXT + " " + " ".join(VARIED))])
    with torch.no_grad():
        hidden = model.hidden(ids)[0]
        exact = model.lm_head(hidden).float()
        model.lm_head_int8 = Int8Head.from_weight(model.lm_head.weight)
        try:
            assert (model.lm_head_int8(hidden) - exact).abs().max() < min(1.0, EXACT_MARGIN / 2)
            for h, e in zip(hidden, exact, strict=True):
                got = full_logits(model, h)
                assert got.argmax() == e.argmax()
                assert abs(got[e.argmax()] - e[e.argmax()]) < 1e-4  # the best row in fp32, not int8
        finally:
            model.lm_head_int8 = None
