import json

import pytest
import torch

from inteliplan.runtime.errors import ModelLoadError
from inteliplan.runtime.llm.generate import SamplingConfig, build_prefix_cache, feed, forward_chunk, generate
from inteliplan.runtime.llm.loading import load_model, permute_qk, unpermute_qk
from inteliplan.runtime.llm.model import ModelConfig


def reference(folder):
    import transformers
    return transformers.AutoModelForCausalLM.from_pretrained(folder, dtype=torch.float32).eval()


CASES = [
    ("llama", {}),
    ("llama", {"tie_word_embeddings": True}),
    ("llama", {"rope_scaling": {"rope_type": "llama3", "factor": 8.0, "low_freq_factor": 1.0,
                                "high_freq_factor": 4.0, "original_max_position_embeddings": 64}}),
    ("qwen2", {}),
    ("mistral", {"sliding_window": 8}),
    ("gemma3", {}),
]


@pytest.mark.parametrize("arch,overrides", CASES)
def test_logits_match_transformers(tiny_ckpt, arch, overrides):
    folder = tiny_ckpt(arch, **overrides)
    ours = load_model(folder).model
    ref = reference(folder)
    tokens = torch.randint(0, ours.cfg.vocab_size, (2, 40), generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        expected = ref(tokens).logits
        got = ours(tokens)
    assert (got - expected).abs().max() < 1e-4


@pytest.mark.parametrize("arch,overrides", [("llama", {}), ("mistral", {"sliding_window": 8}), ("gemma3", {})])
def test_cached_decoding_equals_full_forward(tiny_ckpt, arch, overrides):
    model = load_model(tiny_ckpt(arch, **overrides)).model
    tokens = list(range(5, 35))
    with torch.no_grad():
        full = model(torch.tensor([tokens]))[0]
    model.setup_caches(1, 64)
    first = forward_chunk(model, tokens[:10], 0)
    assert torch.allclose(first, full[9], atol=1e-5)
    chunk = forward_chunk(model, tokens[10:14], 10)  # a multi-token chunk onto the cache
    assert torch.allclose(chunk, full[13], atol=1e-5)
    for i in range(14, 30):
        step = forward_chunk(model, [tokens[i]], i)
        assert torch.allclose(step, full[i], atol=1e-5), i


@pytest.mark.parametrize("arch,overrides", [("qwen2", {}), ("mistral", {"sliding_window": 8}), ("gemma3", {})])
def test_the_captured_step_follows_the_full_forward(tiny_ckpt, arch, overrides):
    """Chunks of 1 to 4 tokens go through the traced Transformer.step, over the whole cache,
    masked (and windowed). One trace serves every chunk size and every cache length."""
    model = load_model(tiny_ckpt(arch, **overrides)).model
    tokens = list(range(5, 45))
    with torch.no_grad():
        full = model(torch.tensor([tokens]))[0]
    for length in (48, 70):
        model.setup_caches(1, length)
        forward_chunk(model, tokens[:10], 0)
        i = 10
        for size in (1, 2, 3, 4, 1, 4, 3, 2, 1, 4, 1, 1, 2, 1):
            with torch.inference_mode():
                rows = model.lm_head(feed(model, tokens[i:i + size], i))
            assert torch.allclose(rows, full[i:i + size], atol=1e-5), (length, i, size)
            i += size
    assert len(model.step_graphs) == 1


def test_a_partly_matching_prefix_is_reused_exactly(tiny_ckpt):
    """A prompt reuses the cached prefix as far as its tokens match it, and no further."""
    lm = load_model(tiny_ckpt())
    prefix = build_prefix_cache(lm.model, [5, 6, 7, 8, 9, 10])
    cases = {(5, 6, 7, 40, 41): 3, (5, 6, 7, 8, 9, 10, 11): 6, (5, 6, 7, 8, 9, 10): 5, (50, 51): 0}
    for prompt, reused in cases.items():
        cfg = SamplingConfig(max_new_tokens=6)
        plain = generate(lm.model, lm.tokenizer, list(prompt), cfg)
        cached = generate(lm.model, lm.tokenizer, list(prompt), cfg, prefix=prefix)
        assert cached.tokens == plain.tokens and abs(cached.score - plain.score) < 1e-4, prompt
        assert (plain.cached, cached.cached) == (0, reused)


def test_sampling_is_reproducible_with_a_seed(tiny_ckpt):
    lm = load_model(tiny_ckpt())
    cfg = SamplingConfig(temperature=1.0, top_p=0.9, max_new_tokens=12, seed=7)
    a = generate(lm.model, lm.tokenizer, [5, 6, 7], cfg)
    b = generate(lm.model, lm.tokenizer, [5, 6, 7], cfg)
    assert a.tokens == b.tokens and len(a.tokens) >= 1
    streamed = []
    generate(lm.model, lm.tokenizer, [5, 6, 7], cfg, on_text=streamed.append)
    assert "".join(streamed) == lm.tokenizer.decode(a.tokens, skip_special=True)


def test_bf16_runs(tiny_ckpt):
    lm = load_model(tiny_ckpt(), dtype=torch.bfloat16)
    g = generate(lm.model, lm.tokenizer, [5, 6, 7], SamplingConfig(max_new_tokens=4))
    assert lm.model.model.embed_tokens.weight.dtype == torch.bfloat16 and g.tokens


def test_qk_permutation_round_trip():
    w = torch.randn(9 * 64, 576)
    assert torch.equal(unpermute_qk(permute_qk(w, 9), 9), w)
    assert not torch.equal(unpermute_qk(w, 9), w)


def test_load_errors_name_the_tensor(tiny_ckpt):
    from safetensors.torch import load_file, save_file
    folder = tiny_ckpt()
    cfg = json.loads((folder / "config.json").read_text())
    state = load_file(str(folder / "model.safetensors"))
    bad = dict(state)
    bad.pop("model.layers.1.mlp.up_proj.weight")
    save_file(bad, str(folder / "model.safetensors"))
    with pytest.raises(ModelLoadError, match=r"missing tensor model\.layers\.1\.mlp\.up_proj\.weight"):
        load_model(folder)
    bad = dict(state)
    bad["model.norm.weight"] = torch.ones(3)
    save_file(bad, str(folder / "model.safetensors"))
    with pytest.raises(ModelLoadError, match=r"model\.norm\.weight has shape \(3,\), expected \(64,\)"):
        load_model(folder)
    (folder / "config.json").write_text(json.dumps({**cfg, "model_type": "gpt_neox"}))
    with pytest.raises(ModelLoadError, match="unsupported model_type 'gpt_neox'"):
        load_model(folder)
    with pytest.raises(ModelLoadError, match="expected a .gguf file, a folder"):
        load_model(folder / "nothing.bin")


def test_config_validation():
    with pytest.raises(Exception, match="unsupported architecture"):
        ModelConfig("gpt2", 10, 8, 1, 2, 2, 16)
    with pytest.raises(Exception, match="not a multiple"):
        ModelConfig("llama", 10, 12, 1, 3, 2, 16)
