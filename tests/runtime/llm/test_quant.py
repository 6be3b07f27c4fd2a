"""4-bit packed inference weights (runtime/llm/quant.py)."""

import pytest
import torch
from torch import nn

from inteliplan.runtime.errors import ConfigError
from inteliplan.runtime.llm.loading import load_model
from inteliplan.runtime.llm.lora import PEFT_PREFIX, merge_state_dict
from inteliplan.runtime.llm.quant import Int4Linear, dequantize, pack_int4, quantize


def q4_grid(w: torch.Tensor) -> torch.Tensor:
    """Weights that already lie on a 4-bit grid, as the GGUF's Q4_1 projections do."""
    return dequantize(*quantize(w))


def test_quantize_recovers_weights_already_on_the_grid():
    torch.manual_seed(0)  # unseeded, a draw now and then put a weight past the half-step bound
    w = q4_grid(torch.randn(64, 96))
    codes, sz = quantize(w)
    assert codes.min() >= 0 and codes.max() <= 15 and sz.shape == (3, 64, 2)
    assert torch.allclose(dequantize(codes, sz), w, atol=1e-6)
    off = torch.randn(64, 96)  # off the grid it is an approximation: within about half a step
    codes, sz = quantize(off)
    step = sz[..., 0].float().t().repeat_interleave(32, 1)
    assert ((dequantize(codes, sz) - off).abs() <= 0.52 * step).all()


@pytest.mark.parametrize("dense", [True, False])  # the prefill copy, and the int4 kernel alone
def test_int4_linear_with_delta_equals_dense_math(dense):
    torch.manual_seed(0)
    w, bias = q4_grid(torch.randn(48, 64)), torch.randn(48)
    a, b = torch.randn(4, 64), torch.randn(48, 4)
    x = torch.randn(2, 5, 64)
    expected = x @ (w + 0.5 * b @ a).t() + bias
    got = Int4Linear.from_weight(w, bias, (a, b, 0.5), dense)(x)
    assert got.shape == (2, 5, 48)
    assert (got - expected).abs().max() < 0.02 * expected.abs().max()  # bf16 activations


def _adapter(model: nn.Module, rank: int = 4) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(3)
    out = {}
    for name, m in model.named_modules():
        if isinstance(m, nn.Linear) and ".layers.1." in name and not name.endswith("k_proj"):
            out[f"{PEFT_PREFIX}{name}.lora_A.weight"] = torch.randn(rank, m.in_features, generator=g) * 0.1
            out[f"{PEFT_PREFIX}{name}.lora_B.weight"] = torch.randn(m.out_features, rank, generator=g) * 0.1
    return out


@pytest.mark.parametrize("arch,dense", [("llama", True), ("llama", False), ("qwen2", False)])
def test_packed_model_follows_the_dense_merged_model(tiny_ckpt, arch, dense):
    folder = tiny_ckpt(arch, intermediate_size=128)
    dense, packed = load_model(folder).model, load_model(folder).model
    with torch.no_grad():
        for m in (dense, packed):  # the base on the 4-bit grid, like the GGUF's projections
            for name, p in m.named_parameters():
                if ".layers." in name and name.endswith("proj.weight"):
                    p.copy_(q4_grid(p))
    adapter = _adapter(dense)
    params = dict(dense.named_parameters())
    base = {k: params[k].detach() for k in params if ".layers." in k and k.endswith("proj.weight")}
    with torch.no_grad():
        for k, v in merge_state_dict(base, adapter, 0.5).items():
            params[k].copy_(v)
    deltas = {k[len(PEFT_PREFIX):-len(".lora_A.weight")]: (v, adapter[k.replace("lora_A", "lora_B")], 0.5)
              for k, v in adapter.items() if k.endswith("lora_A.weight")}
    assert pack_int4(packed, deltas, dense) == 2
    assert packed.model.layers[0].self_attn.qkv is not None
    tokens = torch.randint(0, dense.cfg.vocab_size, (1, 30), generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        expected, got = dense(tokens), packed(tokens)
    assert (got - expected).abs().max() < 0.03 * expected.abs().max()
    assert (got.argmax(-1) == expected.argmax(-1)).float().mean() >= 0.9


def test_packing_errors_are_clear(tiny_ckpt):
    with pytest.raises(ConfigError, match="64x112 projection does not split into groups of 32"):
        pack_int4(load_model(tiny_ckpt()).model)  # the tiny default's MLP is 112 wide
    model = load_model(tiny_ckpt(intermediate_size=128)).model
    with pytest.raises(ConfigError, match="lm_head"):
        pack_int4(model, {"lm_head": (torch.zeros(2, 64), torch.zeros(10, 2), 1.0)})


def test_cli_weight_choices_are_the_planners():
    import argparse

    from inteliplan.runtime.plan_cli import add_weights_flag
    from inteliplan.runtime.planner import WEIGHTS

    p = argparse.ArgumentParser()
    add_weights_flag(p)
    assert tuple(p._option_string_actions["--weights"].choices) == WEIGHTS


def test_cli_search_seconds_sets_the_planners_time_budget():
    """Left out, the planner keeps its own default; 'off' is no limit; a negative value is refused."""
    import argparse

    from inteliplan.runtime.plan_cli import add_weights_flag, planner_options
    from inteliplan.runtime.planner import PlannerConfig

    p = argparse.ArgumentParser()
    add_weights_flag(p)
    assert PlannerConfig(**planner_options(p.parse_args([]))).search_seconds == PlannerConfig().search_seconds
    assert planner_options(p.parse_args(["--search-seconds", "off"])) == {"search_seconds": None}
    assert planner_options(p.parse_args(["--search-seconds", "0.5"])) == {"search_seconds": 0.5}
    with pytest.raises(SystemExit):
        p.parse_args(["--search-seconds", "-1"])
    assert PlannerConfig(**planner_options(p.parse_args([]))).reply_seconds == PlannerConfig().reply_seconds
    assert planner_options(p.parse_args(["--reply-seconds", "off"])) == {"reply_seconds": None}
    assert planner_options(p.parse_args(["--reply-seconds", "4", "--search-seconds", "off"])) == \
        {"reply_seconds": 4.0, "search_seconds": None}
    with pytest.raises(ConfigError, match="reply_seconds must be > 0"):
        PlannerConfig(**planner_options(p.parse_args(["--reply-seconds", "0"])))


def test_auto_weights_pack_only_a_base_already_on_the_4bit_grid(tiny_ckpt):
    """`weights="auto"`: int4 for a base whose projections requantize to themselves, fp32 for
    one they would coarsen (a random model here; Gemma 3's 5- to 8-bit tensors for real)."""
    from inteliplan.runtime.llm.loading import load_model
    from inteliplan.runtime.llm.quant import on_int4_grid

    assert not on_int4_grid(load_model(tiny_ckpt()).model)  # its MLP does not split into groups of 32
    lm = load_model(tiny_ckpt(intermediate_size=128))
    assert not on_int4_grid(lm.model)
    with torch.no_grad():
        for layer in lm.model.model.layers:
            for m in (*[getattr(layer.self_attn, n) for n in ("q_proj", "k_proj", "v_proj", "o_proj")],
                      layer.mlp.gate_proj, layer.mlp.up_proj, layer.mlp.down_proj):
                m.weight.copy_(q4_grid(m.weight))
    assert on_int4_grid(lm.model)
