import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from inteliplan.runtime.errors import ConfigError, DataError, ModelLoadError
from inteliplan.runtime.llm.adapter import AdapterMismatchError, apply_adapter, read_adapter
from inteliplan.runtime.llm.loading import load_model
from inteliplan.runtime.llm.lora import (
    LoRALinear,
    disable_adapter,
    inject_lora,
    lora_state_dict,
    mark_only_lora_trainable,
    merge_state_dict,
)
from inteliplan.train.config import TrainConfig
from inteliplan.train.recipe import train

ROOT = Path(__file__).resolve().parents[2]


def cfg(tiny_base, data, out, **kw) -> TrainConfig:
    base = dict(data=[str(data)], out=str(out), base=str(tiny_base), rank=4, alpha=8, lr=5e-3,
                epochs=2, batch_size=4, max_len=2048, eval_every=2, save_every=2, warmup_steps=1,
                eval_fraction=0.2)
    base.update(kw)
    return TrainConfig(**base)


def test_lora_linear_basics():
    torch.manual_seed(0)
    lin = torch.nn.Linear(8, 6)
    lora = LoRALinear(lin, r=2, alpha=4)
    x = torch.randn(3, 8)
    assert torch.equal(lora(x), lin(x))  # B starts at zero
    torch.nn.init.normal_(lora.lora_B.weight)
    y = lora(x)
    lora.merge()
    lora.merge()  # twice is safe
    assert torch.allclose(lora(x), y, atol=1e-6)
    lora.unmerge()
    lora.unmerge()
    assert torch.allclose(lora(x), y, atol=1e-6)
    model = torch.nn.Sequential(lora)
    with disable_adapter(model):
        assert torch.allclose(model(x), lin(x), atol=1e-6)
    assert torch.allclose(model(x), y, atol=1e-6)


def test_tiny_model_overfits_8_samples_and_base_is_unchanged(tmp_path):
    from tests.runtime.llm.conftest import write_tiny_checkpoint
    # A wider init than the default 0.02: behind the final RMSNorm, a 64-wide random head with
    # 0.02 weights cannot express a confident prediction at all.
    tiny_base = tmp_path / "base"
    write_tiny_checkpoint(tiny_base, initializer_range=0.3)
    lm = load_model(tiny_base)
    before = {k: v.clone() for k, v in lm.model.state_dict().items()}
    objs = ["apple", "mug", "orange", "can", "lime", "cup", "glass", "lemon"]

    def turn(o: str) -> str:  # the contract's five fields: train takes nothing else
        return (f"<history>: none\n<user>: get {o}\n<vision>: {o} seen at shelf\n<feasibility>: {o} reachable\n"
                "<state>: at home, holding nothing")

    rows = [{"messages": [{"role": "system", "content": "plan"}, {"role": "user", "content": turn(o)},
                          {"role": "assistant", "content": f"<robot>: pick({o})"}]} for o in objs]
    (tmp_path / "eight.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    c = cfg(tiny_base, tmp_path / "eight.jsonl", tmp_path / "a", epochs=80, eval_fraction=0.0, lr=3e-2,
            rank=16, alpha=32, batch_size=8, warmup_steps=5, eval_every=1000, save_every=1000)
    out = train(c)
    metrics = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert metrics[-1]["loss"] < 0.1 * metrics[0]["loss"], (metrics[0]["loss"], metrics[-1]["loss"])
    after = load_model(tiny_base).model.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert (out / "loss.png").stat().st_size > 1000


def test_merged_equals_unmerged_and_round_trip(tiny_base, small_data, tmp_path):
    out = train(cfg(tiny_base, small_data, tmp_path / "a", max_steps=3))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["datasets"][0]["manifest_sha256"] and manifest["datasets"][0]["train_sha256"]
    assert manifest["base"]["sha256"] and manifest["metrics"]["steps"] == 3
    lm = load_model(tiny_base)
    inject_lora(lm.model, 4, 8)
    from inteliplan.runtime.llm.lora import load_lora_state_dict
    load_lora_state_dict(lm.model, load_file(str(out / "adapter_model.safetensors")))
    x = torch.randint(0, 200, (2, 20))
    with torch.no_grad():
        unmerged = lm.model(x)
    merged_lm = load_model(tiny_base)
    apply_adapter(merged_lm, out)
    with torch.no_grad():
        assert torch.allclose(merged_lm.model(x), unmerged, atol=1e-5)
    # the pure merge leaves its input untouched
    base = {k: v.clone() for k, v in load_model(tiny_base).model.state_dict().items()}
    adapter = read_adapter(out, load_model(tiny_base))
    assert adapter.drafts is not None and adapter.drafts.table  # the training replies' drafts
    merged = merge_state_dict(base, adapter.weights, adapter.scaling)
    assert not torch.equal(merged["model.layers.0.self_attn.q_proj.weight"],
                           base["model.layers.0.self_attn.q_proj.weight"])


def test_exact_resume(tiny_base, small_data, tmp_path):
    full = train(cfg(tiny_base, small_data, tmp_path / "full", dropout=0.1))
    assert train(cfg(tiny_base, small_data, tmp_path / "part", dropout=0.1, stop_after=3)) is None
    resumed = train(cfg(tiny_base, small_data, tmp_path / "part", dropout=0.1, resume=True))
    a = load_file(str(full / "adapter_model.safetensors"))
    b = load_file(str(resumed / "adapter_model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ConfigError, match="different config"):
        train(cfg(tiny_base, small_data, tmp_path / "part", resume=True, lr=1e-3))


def test_wrong_base_is_refused(tiny_base, small_data, tmp_path):
    out = train(cfg(tiny_base, small_data, tmp_path / "a", max_steps=1))
    from tests.runtime.llm.conftest import write_tiny_checkpoint
    other = tmp_path / "other"
    write_tiny_checkpoint(other, num_hidden_layers=1)
    with pytest.raises(AdapterMismatchError, match="trained on base"):
        apply_adapter(load_model(other), out)
    (out / "drafts.json").write_text((out / "drafts.json").read_text().replace("[", "[ ", 1))
    with pytest.raises(ModelLoadError, match="drafts.json: sha256 differs"):
        read_adapter(out, load_model(tiny_base))


def test_malformed_jsonl_names_the_line(tiny_base, small_data, tmp_path):
    bad = tmp_path / "bad.jsonl"
    good = (small_data / "train.jsonl").read_text().splitlines()[0]
    bad.write_text(good + '\n{"messages": oops}\n')
    with pytest.raises(DataError, match=r"bad.jsonl:2: expected one JSON object per line"):
        train(cfg(tiny_base, bad, tmp_path / "a"))
    bad.write_text('{"messages": [{"role": "user", "content": "hi"}]}\n')
    with pytest.raises(DataError, match=r"bad.jsonl:1: expected the last message to be the assistant"):
        train(cfg(tiny_base, bad, tmp_path / "a"))


def test_config_rejects_unknown_keys_and_bad_values(tmp_path):
    with pytest.raises(ConfigError, match="unknown train config key 'learning_rate'"):
        TrainConfig.from_dict({"data": ["x"], "learning_rate": 1.0})
    with pytest.raises(ConfigError, match="rank"):
        TrainConfig(data=["x"], rank=0)


def test_lora_layers_trains_only_the_top(tiny_base, small_data, tmp_path):
    out = train(cfg(tiny_base, small_data, tmp_path / "a", max_steps=2, lora_layers=1))
    keys = load_file(str(out / "adapter_model.safetensors")).keys()
    assert keys and all(".layers.1." in k for k in keys)
    assert json.loads((out / "adapter_config.json").read_text())["layers_to_transform"] == [1]


def test_peft_loads_our_adapter(tiny_base, small_data, tmp_path):
    peft = pytest.importorskip("peft")
    import transformers
    out = train(cfg(tiny_base, small_data, tmp_path / "a", max_steps=3))
    ref = transformers.AutoModelForCausalLM.from_pretrained(tiny_base, dtype=torch.float32)
    ref = peft.PeftModel.from_pretrained(ref, out).eval()
    ours = load_model(tiny_base)
    apply_adapter(ours, out)
    x = torch.randint(0, 200, (1, 16))
    with torch.no_grad():
        assert torch.allclose(ref(x).logits, ours.model(x), atol=1e-4)


def test_ddp_two_processes_match_one(tiny_base, small_data, tmp_path):
    common = ["--data", str(small_data), "--base", str(tiny_base), "--rank", "4", "--alpha", "8",
              "--max-steps", "3", "--max-len", "2048", "--warmup-steps", "1", "--eval-fraction", "0.2"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2",
                    "-m", "inteliplan.train.recipe", *common, "--batch-size", "2", "--out", str(tmp_path / "ddp")],
                   check=True, env=env, cwd=ROOT, capture_output=True)
    subprocess.run([sys.executable, "-m", "inteliplan.train.recipe", *common, "--batch-size", "4",
                    "--out", str(tmp_path / "one")], check=True, env=env, cwd=ROOT, capture_output=True)
    a = load_file(str(tmp_path / "ddp" / "adapter_model.safetensors"))
    b = load_file(str(tmp_path / "one" / "adapter_model.safetensors"))
    # Adam divides each gradient by its own size, so a weight whose gradient is at rounding-noise
    # level (some k_proj directions barely move the softmax) steps by about ±lr either way: the
    # summation order of two processes flips a few, and the moments carry them on (measured: 0.9%
    # of the weights after these 3 steps). What must match is the rest: a run that trained on a
    # half batch alone, as a rank without the all-reduce would, differs on 74%.
    off = sum(int(((a[k] - b[k]).abs() > 1e-5).sum()) for k in a)
    assert off <= 0.05 * sum(v.numel() for v in a.values())


def test_mark_only_lora_trainable():
    model = torch.nn.Sequential(torch.nn.Linear(4, 4))
    model[0].q_proj = torch.nn.Linear(4, 4)
    inject_lora(model, 2, 4, targets=("q_proj",))
    params = mark_only_lora_trainable(model)
    assert len(params) == 2 and all(p.requires_grad for p in params)
    assert not model[0].weight.requires_grad and len(lora_state_dict(model)) == 2


def test_export_gguf_and_merged(tiny_base, small_data, tmp_path):
    import gguf

    from inteliplan.runtime.llm.loading import permute_qk
    from inteliplan.train.export import export_gguf, export_merged
    out = train(cfg(tiny_base, small_data, tmp_path / "a", max_steps=2))
    lm = load_model(tiny_base)
    path = export_gguf(out, lm, tmp_path / "lora.gguf")
    reader = gguf.GGUFReader(str(path))
    assert reader.fields["general.type"].contents() == "adapter"
    tensors = {t.name: t for t in reader.tensors}
    weights = load_file(str(out / "adapter_model.safetensors"))
    key = "base_model.model.model.layers.0.self_attn.q_proj.lora_B.weight"
    got = torch.from_numpy(tensors["blk.0.attn_q.weight.lora_b"].data.copy()).reshape(weights[key].shape)
    assert torch.allclose(got, permute_qk(weights[key], lm.model.cfg.n_heads))
    merged_dir = export_merged(out, lm, tmp_path / "merged")
    merged = load_model(merged_dir)
    applied = load_model(tiny_base)
    apply_adapter(applied, out)
    x = torch.randint(0, 200, (1, 12))
    with torch.no_grad():
        assert torch.allclose(merged.model(x), applied.model(x), atol=1e-5)



@pytest.mark.parametrize("cached_bottom", [False, True])
def test_packed_rows_have_the_padded_batch_loss(tiny_base, small_data, tmp_path, cached_bottom):
    from inteliplan.datagen.generate import DatagenConfig, generate
    from inteliplan.train import data as D
    from inteliplan.train.recipe import cache_bottom, loss_sum

    lm = load_model(tiny_base)
    kitchen = generate(DatagenConfig("kitchen", tmp_path / "kitchen", seed=1, size=3, eval_size=1))
    rows = D.read_jsonl(small_data / "train.jsonl")[:4] + D.read_jsonl(kitchen / "train.jsonl")
    examples = D.encode(rows, lm.tokenizer, 2048, "x")  # two templates: two system prompts
    assert len(D.prefix_groups(examples)) == 2
    first = 1 if cached_bottom else 0
    if cached_bottom:
        examples = cache_bottom(lm.model, examples, first, batch=3)
    torch.manual_seed(0)
    inject_lora(lm.model, 4, 8, 0.0, ("q_proj", "v_proj"), tuple(range(first, lm.model.cfg.n_layers)))
    for m in lm.model.modules():
        if isinstance(m, LoRALinear):
            torch.nn.init.normal_(m.lora_B.weight)  # a non-zero adapter, so the LoRA path matters
    params = mark_only_lora_trainable(lm.model)
    padded = [D.pad(examples, lm.tokenizer.eos_ids[0])]
    packed = D.pack(examples)
    assert len(packed) == 2 and all(b.prefix > 20 and b.ids.shape[0] == 1 for b in packed)  # each prompt once
    assert sum(b.ids.shape[1] for b in packed) == sum(len(e.ids) for e in examples) - sum(
        b.prefix * (len(b.members) - 1) for b in packed)  # no padding
    a, n = loss_sum(lm.model, padded, first)
    b, m = loss_sum(lm.model, packed, first)
    assert n == m and torch.allclose(a, b, rtol=1e-5)
    a.backward()
    grads = [p.grad.clone() for p in params]
    lm.model.zero_grad()
    b.backward()
    for g, p in zip(grads, params, strict=True):
        assert torch.allclose(g, p.grad, rtol=1e-4, atol=1e-6)  # the same update, not only the loss


def test_cached_bottom_is_the_plain_forward(tiny_base, small_data):
    from inteliplan.train import data as D
    from inteliplan.train.recipe import cache_bottom

    lm = load_model(tiny_base)
    examples = D.encode(D.read_jsonl(small_data / "train.jsonl")[:5], lm.tokenizer, 2048, "x")
    cached = cache_bottom(lm.model, examples, 1, batch=3)
    with torch.no_grad():
        for e, c in zip(examples, cached, strict=True):
            plain = lm.model.run_layers(lm.model.model.embed(torch.tensor([e.ids])), 0, 1)[0]
            assert c.bottom.shape == plain.shape and torch.allclose(c.bottom, plain, atol=1e-5)



def test_a_merged_export_replaces_an_earlier_one_whole(tiny_base, small_data, tmp_path):
    """Exported twice into one folder: the second is the whole folder (a stale file from the
    first, such as a shard index, would win over the new weights), with its manifest."""
    from inteliplan.runtime.outputs import OutputError, prepare_output
    from inteliplan.train.export import MERGED_KIND, export_merged

    out = train(cfg(tiny_base, small_data, tmp_path / "a", max_steps=1))
    lm = load_model(tiny_base)
    merged = export_merged(out, lm, tmp_path / "merged")
    manifest = json.loads((merged / "manifest.json").read_text())
    (merged / "model.safetensors.index.json").write_text("{}")  # as an earlier export that listed it
    (merged / "manifest.json").write_text(json.dumps({**manifest, "files": [*manifest["files"],
                                                                             "model.safetensors.index.json"]}))
    again = export_merged(out, lm, prepare_output(merged, MERGED_KIND))
    assert not (again / "model.safetensors.index.json").exists()
    assert json.loads((again / "manifest.json").read_text())["kind"] == MERGED_KIND
    load_model(again)
    (again / "notes.txt").write_text("mine")  # a file the export did not write: refused, kept
    with pytest.raises(OutputError, match="notes.txt, which this toolkit did not write"):
        prepare_output(again, MERGED_KIND)
    assert (again / "notes.txt").read_text() == "mine"


def test_a_gemma3_base_trains_and_its_merged_export_reloads(small_data, tmp_path):
    """Gemma's norms are stored as w for x * (1 + w): the merged export writes them back that
    way, so the folder reloads as the same model."""
    from inteliplan.train.export import export_merged
    from tests.runtime.llm.conftest import write_tiny_checkpoint

    base = tmp_path / "gemma"
    write_tiny_checkpoint(base, "gemma3", max_position_embeddings=1024)
    out = train(cfg(base, small_data, tmp_path / "a", max_steps=2, lora_layers=None))
    applied = load_model(base)
    apply_adapter(applied, out)
    merged = load_model(export_merged(out, load_model(base), tmp_path / "merged"))
    x = torch.randint(0, 200, (1, 12))
    with torch.no_grad():
        assert torch.allclose(merged.model(x), applied.model(x), atol=1e-5)


def test_init_starts_from_the_adapter_and_the_manifest_says_so(tiny_base, small_data, tmp_path):
    from inteliplan.runtime.llm.adapter import read_manifest
    from inteliplan.train.recipe import setup

    first = train(cfg(tiny_base, small_data, tmp_path / "a", max_steps=3))
    weights = load_file(str(first / "adapter_model.safetensors"))
    run, _, _ = setup(cfg(tiny_base, small_data, tmp_path / "b", init=str(first)))
    assert all(torch.equal(v, weights[k]) for k, v in lora_state_dict(run.model).items())  # not LoRA's zero B
    warm = train(cfg(tiny_base, small_data, tmp_path / "b", init=str(first), max_steps=1))
    manifest = read_manifest(warm)
    assert manifest["init"] == {"path": str(first), "adapter_model_sha256": read_manifest(first)["files"][
        "adapter_model.safetensors"]}
    with pytest.raises(ConfigError, match="--rank 4"):
        setup(cfg(tiny_base, small_data, tmp_path / "c", init=str(first), rank=8))
    with pytest.raises(ConfigError, match="--lora-layers"):
        setup(cfg(tiny_base, small_data, tmp_path / "c", init=str(first), lora_layers=1))
    with pytest.raises(ConfigError, match="--alpha 8"):
        setup(cfg(tiny_base, small_data, tmp_path / "c", init=str(first), alpha=16))


def test_seeds_train_one_adapter_each(tiny_base, small_data, tmp_path):
    from inteliplan.cli import main
    from inteliplan.runtime.llm.adapter import read_manifest

    out = tmp_path / "ad"
    assert main(["train", "--data", str(small_data), "--out", str(out), "--base", str(tiny_base), "--rank", "4",
                 "--alpha", "8", "--max-steps", "2", "--max-len", "2048", "--seeds", "0", "1"]) == 0
    seeds = [read_manifest(tmp_path / f"ad-seed{s}")["train_config"]["seed"] for s in (0, 1)]
    assert seeds == [0, 1] and not out.exists()
    a, b = (load_file(str(tmp_path / f"ad-seed{s}" / "adapter_model.safetensors")) for s in (0, 1))
    assert any(not torch.equal(a[k], b[k]) for k in a)
