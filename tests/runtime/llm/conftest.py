"""Tiny random checkpoints in Hugging Face format, written by the tests themselves."""

import json
from collections import Counter

import pytest
import regex
import torch

from inteliplan.runtime.llm.pretokenize import GPT2_PATTERN
from inteliplan.runtime.llm.tokenizer import BYTE_LEVEL, added_token, bpe_model, tokenizer_document
from tests.conftest import CHATML

TEXT = [
    "bring me the orange from the dining table", "go(kitchen_counter), pick(apple)",
    "I cannot find the mug. Do you have any guidance?", "the quick brown fox 123 jumps",
] * 20


SPECIALS = ["<|endoftext|>", "<|im_start|>", "<|im_end|>"]


def byte_alphabet() -> list[str]:
    """GPT-2's printable stand-in for each byte, in byte order (what ByteLevel maps bytes to)."""
    kept = [*range(ord("!"), ord("~") + 1), *range(0xA1, 0xAC + 1), *range(0xAE, 0xFF + 1)]
    extra = iter(range(256, 512))
    return [chr(b) if b in kept else chr(next(extra)) for b in range(256)]


def tiny_tokenizer(size: int = 300) -> dict:
    """A byte-level BPE learnt from TEXT (the most frequent pair merged first), as a tokenizer.json
    document; the special tokens take ids 0-2, as the tiny configs' bos and eos say."""
    alphabet = byte_alphabet()
    words = Counter(tuple(alphabet[b] for b in w.encode()) for t in TEXT for w in regex.findall(GPT2_PATTERN, t))
    vocab = {t: i for i, t in enumerate(SPECIALS + sorted(alphabet))}
    merges = []
    while len(vocab) < size:
        pairs = Counter()
        for w, n in words.items():
            for pair in zip(w, w[1:], strict=False):
                pairs[pair] += n
        if not pairs:
            break
        (a, b), _ = min(pairs.items(), key=lambda kv: (-kv[1], kv[0]))
        merges.append([a, b])
        vocab[a + b] = len(vocab)
        merged: Counter = Counter()
        for w, n in words.items():
            merged[_merge(w, a, b)] += n
        words = merged
    return tokenizer_document(bpe_model(vocab, merges), normalizer=None, pre_tokenizer=BYTE_LEVEL,
                              decoder=dict(BYTE_LEVEL, add_prefix_space=True),
                              added=[added_token(i, t, special=True) for i, t in enumerate(SPECIALS)])


def _merge(word: tuple[str, ...], a: str, b: str) -> tuple[str, ...]:
    out, i = [], 0
    while i < len(word):
        if i + 1 < len(word) and word[i] == a and word[i + 1] == b:
            out.append(a + b)
            i += 2
        else:
            out.append(word[i])
            i += 1
    return tuple(out)


def write_tiny_checkpoint(folder, arch: str = "llama", **overrides) -> None:
    import transformers

    tk = tiny_tokenizer()
    common = dict(vocab_size=len(tk["model"]["vocab"]), hidden_size=64, intermediate_size=112,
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
    (folder / "tokenizer.json").write_text(json.dumps(tk))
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
    from inteliplan.runtime.llm.loading import load_model

    folder = tmp_path_factory.mktemp("tiny") / "ckpt"
    write_tiny_checkpoint(folder)
    return load_model(folder)
