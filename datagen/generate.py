"""`inteliplan datagen`: write train.jsonl, the seen/unseen evaluation splits, a card and a manifest.

Everything is written to a temporary folder beside the target and renamed into place at the end,
so a failure never leaves half a dataset behind. The same seed gives byte-identical files.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import random
import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from inteliplan.datagen.families import FAMILIES, PLANNING_FAMILIES, SPLIT_FAMILIES
from inteliplan.datagen.families.common import Ctx, HeldOut, Round, Unfit
from inteliplan.runtime import contract as C
from inteliplan.runtime.errors import ConfigError, TemplateError
from inteliplan.runtime.outputs import swap_in
from inteliplan.runtime.template import Template, available_templates, load_template, read_json, templates_root

GENERATOR_VERSION = 12
# The paper's four splits, and one of words held out of training (seen phrasings, seen objects).
SPLITS = (*(f"{c}_cmd-{o}_obj" for c in ("seen", "unseen") for o in ("seen", "unseen")), "unseen_words")
PARTS = ("planning", "explanation", "recovery")
EXPLAIN_CATEGORIES = ("vision", "feasibility", "ambiguous_reference", "ambiguous_task")
RECOVER_CATEGORIES = (*EXPLAIN_CATEGORIES, "execution")

@dataclass(frozen=True)
class DatagenConfig:
    template: str
    out: Path
    seed: int = 0
    # 300 left the rarer families (pick, put away) with a dozen samples each; the split families'
    # minimal pairs (pick/fetch, every side, a second question) take 480 of these, the wider
    # language's families 160, tours, errands, negation and places for someone else 50.
    size: int = 690
    eval_size: int = 40  # samples per split part
    # The share of the seen objects' aliases and of the kinds' phrases that training never says
    # (drawn with `seed`; the manifest lists them): the `unseen_words` split says them.
    unseen_share: float = 0.25

    def __post_init__(self):
        if self.size < 1 or self.eval_size < 1:
            raise ConfigError("size and eval_size must be at least 1")
        if not 0 <= self.unseen_share < 1:
            raise ConfigError(f"unseen_share must lie in [0, 1), not {self.unseen_share}")
        if self.template not in available_templates() and not Path(self.template).is_dir():
            raise ConfigError(f"unknown template {self.template!r}; known: {', '.join(available_templates())}")


def sample_record(t: Template, r: Round, split: str, part: str) -> dict:
    reply = C.render_reply(r.reply)
    meta = {
        "template": t.name, "split": split, "part": part, "family": r.family,
        "category": r.category, "round": r.index,
        "reply_kind": "plan" if isinstance(r.reply, C.Plan) else "message",
        "objects": [n for n, _ in r.mentions], "expected": reply,
        "goal": r.goal.to_dict() if r.goal else None, "start": r.start.to_dict(),
        "out_of_view": sorted(r.out_of_view), "vocab_objects": list(C.plan_objects(r.inputs)),
        "phrase_ids": list(r.phrase_ids), "inputs": r.inputs.to_dict(),
    }
    return {"messages": C.build_messages(t, r.inputs, reply), "meta": meta}


def family_weights(t: Template) -> dict[str, int]:
    """Each family's share of train.jsonl, in samples: the template's `datagen.json`, or the
    default beside the templates (`robot_templates/datagen.json`, the apartment's). Why the
    shares are what they are: robot_templates/README.md."""
    path = t.folder / "datagen.json"
    if not path.is_file():
        path = templates_root() / "datagen.json"
    raw = read_json(path)
    weights = raw.get("weights")
    if not isinstance(weights, dict) or set(raw) != {"weights"}:
        raise TemplateError(str(path), "weights", "one key, weights: an object of family names to sample counts")
    for name, w in weights.items():
        if name not in FAMILIES:
            near = difflib.get_close_matches(name, FAMILIES, 1)
            hint = f" ({near[0]}?)" if near else ""
            raise TemplateError(str(path), f"weights.{name}", f"a family of datagen{hint}")
        if not isinstance(w, int) or isinstance(w, bool) or w < 0:
            raise TemplateError(str(path), f"weights.{name}", "a whole number of 0 or more")
    if not any(weights.values()):
        raise TemplateError(str(path), "weights", "at least one family above 0")
    return {k: v for k, v in weights.items() if v}


def draw(ctx: Ctx, families: dict[str, int]) -> list[Round]:
    names = sorted(families)
    while True:
        name = ctx.rng.choices(names, weights=[families[n] for n in names])[0]
        try:
            return FAMILIES[name](ctx)
        except Unfit:
            continue


def most_behind(weights: dict[str, int], made: Counter, total: int) -> str:
    """The family furthest below its share of the samples written so far (ties: by name)."""
    scale = (total + 1) / sum(weights.values())
    return max(sorted(weights), key=lambda f: weights[f] * scale - made[f])


def held_out(t: Template, share: float, seed: int) -> HeldOut:
    """`share` of the seen objects' aliases and of the kinds' phrases, drawn with `seed`. A kind
    keeps at least one phrase, and a phrase whose words another phrase of the template holds
    ("soda" of "soda can", "snack" of "a healthy snack") is not drawn: training would say it."""
    articles = t.lang.words["articles"]

    def bare(p: str) -> str:
        first, _, rest = p.lower().partition(" ")
        return rest if first in articles and rest else p.lower()

    every = [p for o in t.objects.values() for p in (*o.phrases, *o.aliases)]
    every += [p for k in t.kinds().values() for p in k.phrases]
    every += [p for loc in t.locations.values() for p in loc.phrases]

    def inside_another(p: str) -> bool:
        return any(q != p and f" {bare(p)} " in f" {q.lower()} " for q in every)

    rng = random.Random(f"{seed}/unseen_words")
    aliases = sorted((n, a) for n in t.objects_where(True) for a in t.objects[n].aliases if not inside_another(a))
    kinds = sorted((n, p) for n, k in t.kinds().items() if len(k.phrases) > 1 for p in k.phrases
                   if not inside_another(p))
    held_kinds: set[tuple[str, str]] = set()
    for name, p in rng.sample(kinds, round(share * len(kinds))):
        if sum(1 for q in t.kinds()[name].phrases if (name, q) not in held_kinds) > 1:
            held_kinds.add((name, p))
    return HeldOut(frozenset(rng.sample(aliases, round(share * len(aliases)))), frozenset(held_kinds))


def make_train(t: Template, cfg: DatagenConfig, rng: random.Random, held: HeldOut) -> list[dict]:
    seen = t.objects_where(True)
    ctx = Ctx(t, rng, seen, "seen", seen, wide=True, held=held)
    weights = family_weights(t)
    out, keys, made, misses = [], set(), Counter(), Counter()
    with tqdm(total=cfg.size, desc=f"train {t.name}", unit="sample") as bar:
        while len(out) < cfg.size:
            family = most_behind(weights, made, len(out))
            try:
                rounds = FAMILIES[family](ctx)
            except Unfit:
                rounds = []
            new = 0
            for r in rounds:
                rec = sample_record(t, r, "train", "train")
                key = json.dumps(rec["messages"])
                if key in keys or len(out) >= cfg.size:
                    continue
                keys.add(key)
                out.append(rec)
                new += 1
                bar.update(1)
            made[family] += new
            misses[family] = 0 if new else misses[family] + 1
            if misses[family] >= 200:  # this template cannot give this family (or no new samples)
                del weights[family]
                if not weights:
                    raise ConfigError(f"template {t.name!r}: no family can produce new samples")
    return out


def part_of(r: Round) -> tuple[str, str | None]:
    if r.category is None:
        return "planning", r.family
    if isinstance(r.reply, C.Message):
        return "explanation", r.category
    return "recovery", r.category


def make_split(t: Template, cfg: DatagenConfig, rng: random.Random, split: str,
               train_keys: set[str], held: HeldOut) -> dict[str, list[dict]]:
    words = split == "unseen_words"
    cmd, obj = ("seen", "seen") if words else (split.split("-")[0].split("_")[0], split.split("-")[1].split("_")[0])
    pool = t.objects_where(obj == "seen")
    ctx = Ctx(t, rng, pool, cmd, pool, held=held, unseen_words=words)
    # Not every family says a word that can be held out ("go to the table"): in the words'
    # split, a family or category may take up to half of its part.
    def cap(keys: tuple[str, ...]) -> dict[str, float]:
        return {k: cfg.eval_size / (2 if words else len(keys)) for k in keys}

    quotas = {"planning": cap(PLANNING_FAMILIES), "explanation": cap(EXPLAIN_CATEGORIES),
              "recovery": cap(RECOVER_CATEGORIES)}
    said = held.words()
    parts: dict[str, list[dict]] = {p: [] for p in PARTS}
    if words and not said:
        return parts  # nothing held out: the split has nothing to say
    counts: Counter = Counter()
    weights = {f: 1 for f in SPLIT_FAMILIES}
    for _ in range(200 * cfg.eval_size):
        if all(len(parts[p]) >= cfg.eval_size for p in PARTS):
            break
        for r in draw(ctx, weights):
            part, key = part_of(r)
            if len(parts[part]) >= cfg.eval_size or counts[part, key] >= quotas[part][key]:
                continue
            rec = sample_record(t, r, split, part)
            if json.dumps(rec["messages"]) in train_keys or (words and not says_any(r.inputs, said)):
                continue
            counts[part, key] += 1
            parts[part].append(rec)
    return parts


def says_any(inputs: C.PromptInputs, words: tuple[str, ...]) -> bool:
    """Whether the person's words in a round hold one of `words` whole."""
    said = " ".join((*(h.user for h in inputs.history), inputs.user)).lower()
    padded = " " + "".join(c if c.isalnum() or c in "'-" else " " for c in said) + " "
    return any(f" {w.lower()} " in padded for w in words)


def write_jsonl(path: Path, records: list[dict]) -> None:
    with path.open("w", encoding="utf-8") as f:
        for rec in records:
            f.write(json.dumps(rec, ensure_ascii=False, sort_keys=True) + "\n")


def sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def generate(cfg: DatagenConfig) -> Path:
    t = load_template(cfg.template)
    rng = random.Random(cfg.seed)
    held = held_out(t, cfg.unseen_share, cfg.seed)
    train = make_train(t, cfg, rng, held)
    keys = {json.dumps(r["messages"]) for r in train}
    splits = {s: make_split(t, cfg, random.Random(f"{cfg.seed}/{s}"), s, keys, held)
              for s in tqdm(SPLITS, desc="eval splits", unit="split")}
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write_jsonl(tmp / "train.jsonl", train)
        for s, parts in splits.items():
            (tmp / "eval" / s).mkdir(parents=True)
            for p, recs in parts.items():
                write_jsonl(tmp / "eval" / s / f"{p}.jsonl", recs)
        (tmp / "dataset_card.md").write_text(dataset_card(t, cfg, train, splits), encoding="utf-8")
        write_manifest(tmp, t, cfg, held)
        swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def write_manifest(folder: Path, t: Template, cfg: DatagenConfig, held: HeldOut) -> None:
    files = sorted(p for p in folder.rglob("*.jsonl"))
    manifest = {
        "kind": "inteliplan-dataset", "generator_version": GENERATOR_VERSION,
        "template": t.name, "template_sha256": t.sha256, "seed": cfg.seed, "size": cfg.size,
        "eval_size": cfg.eval_size, "unseen_words": {"share": cfg.unseen_share, **held.to_dict()},
        "files": {str(p.relative_to(folder)): sha256_file(p) for p in files},
    }
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def manifest_hash(folder: Path) -> str:
    """The dataset's identity: the sha256 of its manifest, which pins every file's hash."""
    return sha256_file(Path(folder) / "manifest.json")



def _table(counter: Counter, head: str) -> str:
    rows = [f"| {head} | samples |", "|---|---:|"]
    rows += [f"| {k} | {v} |" for k, v in sorted(counter.items(), key=lambda kv: str(kv[0]))]
    return "\n".join(rows)


def dataset_card(t: Template, cfg: DatagenConfig, train: list[dict], splits) -> str:
    meta = [r["meta"] for r in train]
    lines = [
        f"# InteLiPlan dataset: template `{t.name}`", "",
        f"Generated by `inteliplan datagen --template {t.name} --seed {cfg.seed} "
        f"--size {cfg.size} --eval-size {cfg.eval_size} --unseen-share {cfg.unseen_share}`.", "",
        f"train.jsonl: {len(train)} samples in the chat-messages format, each with a `meta` "
        "record (family, failure category, round, objects, expected reply, goal, start state).",
        "", "## Train: by family", _table(Counter(m["family"] for m in meta), "family"),
        "", "## Train: by failure category", _table(
            Counter(m["category"] or "none" for m in meta), "category"),
        "", "## Train: by round", _table(Counter(m["round"] for m in meta), "round"),
        "", "## Evaluation splits", "| split | planning | explanation | recovery |",
        "|---|---:|---:|---:|",
    ]
    lines += [f"| {s} | " + " | ".join(str(len(parts[p])) for p in PARTS) + " |"
              for s, parts in splits.items()]
    lines += ["", "Unseen objects and unseen phrasings never appear in train.jsonl, nor do the words held out for",
              "`unseen_words` (the manifest's `unseen_words`: whole aliases and kind phrases).", ""]
    return "\n".join(lines)
