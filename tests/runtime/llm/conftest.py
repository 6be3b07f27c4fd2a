"""Tiny random checkpoints in Hugging Face format, written by the tests themselves."""

import json

import pytest
import torch
from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

from tests.conftest import CHATML

TEXT = [
    "bring me the orange from the dining table", "go(kitchen_counter), pick(apple)",
    "I cannot find the mug. Do you have any guidance?", "the quick brown fox 123 jumps",
] * 20


def tiny_tokenizer() -> Tokenizer:
    tk = Tokenizer(models.BPE())
    tk.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tk.decoder = decoders.ByteLevel()
    specials = ["<|endoftext|>", "<|im_start|>", "<|im_end|>"]
    trainer = trainers.BpeTrainer(vocab_size=300, special_tokens=specials,
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    tk.train_from_iterator(TEXT, trainer)
    return tk


def write_tiny_checkpoint(folder, arch: str = "llama", **overrides) -> None:
    import transformers

    tk = tiny_tokenizer()
    common = dict(vocab_size=tk.get_vocab_size(), hidden_size=64, intermediate_size=112,
                  num_hidden_layers=2, num_attention_heads=4, num_key_value_heads=2,
                  max_position_embeddings=256, rms_norm_eps=1e-6, rope_theta=10000.0,
                  eos_token_id=2, bos_token_id=1, tie_word_embeddings=False)
    common.update(overrides)
    if arch == "gemma3":  # six layers: five sliding ones and a global one, as Gemma 3 alternates
        common.update(num_hidden_layers=6, head_dim=16, query_pre_attn_scalar=24, sliding_window=8,
                      num_key_value_heads=1)
        common.update(overrides)
    cls = {"llama": (transformers.LlamaConfig, transformers.LlamaForCausalLM),
           "qwen2": (transformers.Qwen2Config, transformers.Qwen2ForCausalLM),
           "mistral": (transformers.MistralConfig, transformers.MistralForCausalLM),
           "gemma3": (transformers.Gemma3TextConfig, transformers.Gemma3ForCausalLM)}[arch]
    torch.manual_seed(0)
    model = cls[1](cls[0](**common)).eval()
    with torch.no_grad():  # random biases and norms, so that the qkv-bias and norm-offset paths run
        for name, p in model.named_parameters():
            if name.endswith("bias") or name.endswith("norm.weight"):
                p.normal_(0, 0.5)
    model.save_pretrained(folder, safe_serialization=True)
    tk.save(str(folder / "tokenizer.json"))
    (folder / "tokenizer_config.json").write_text(json.dumps(
        {"chat_template": CHATML, "eos_token": "<|im_end|>"}))


@pytest.fixture
def tiny_ckpt(tmp_path):
    def make(arch="llama", **overrides):
        folder = tmp_path / f"{arch}_ckpt"
        write_tiny_checkpoint(folder, arch, **overrides)
        return folder
    return make


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A loaded tiny random model, shared by a module's tests."""
    from runtime.llm.loading import load_model

    folder = tmp_path_factory.mktemp("tiny") / "ckpt"
    write_tiny_checkpoint(folder)
    return load_model(folder)
