"""`inteliplan chat "..."`: talk to the base model (with an adapter if given), for debugging."""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("text", help="the user message")
    p.add_argument("--base", default=None,
                   help="a .gguf file, an HF folder, or a name: smollm2-135m (the default), gemma3-270m")
    p.add_argument("--adapter", default=None, help="an adapter folder to merge first")
    p.add_argument("--system", default=None, help="an optional system message")
    p.add_argument("--max-new-tokens", type=int, default=128)
    p.add_argument("--temperature", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=None)


def run(args: argparse.Namespace) -> int:
    from inteliplan.runtime.contract import render_chat
    from inteliplan.runtime.llm.adapter import apply_adapter
    from inteliplan.runtime.llm.generate import SamplingConfig, generate
    from inteliplan.runtime.llm.loading import load_model

    lm = load_model(args.base)
    if args.adapter:
        apply_adapter(lm, args.adapter)
    msgs = ([{"role": "system", "content": args.system}] if args.system else []) + [
        {"role": "user", "content": args.text}]
    prompt = render_chat(msgs, lm.tokenizer.chat_template, add_generation_prompt=True)
    cfg = SamplingConfig(args.temperature, 1.0, args.max_new_tokens, args.seed)
    g = generate(lm.model, lm.tokenizer, lm.tokenizer.encode(prompt), cfg,
                 on_text=lambda s: print(s, end="", flush=True))
    print()
    rate = g.sampled / g.decode_s if g.decode_s else 0.0
    print(f"[{g.prompt_tokens} prompt tokens in {g.prefill_s:.2f} s; {g.sampled} tokens at {rate:.1f} tok/s]",
          file=sys.stderr)
    return 0
