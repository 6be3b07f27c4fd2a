"""The runtime ships onboard alone: it must never import datagen or train."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_runtime_never_imports_datagen_or_train():
    offenders = {str(p.relative_to(ROOT)): imported_modules(p) & {"datagen", "train"}
                 for p in (ROOT / "runtime").rglob("*.py")}
    assert not {k: v for k, v in offenders.items() if v}


def test_product_code_has_no_peft_trl_or_hf_trainer():
    for pkg in ("runtime", "train", "datagen"):
        for p in (ROOT / pkg).rglob("*.py"):
            assert not imported_modules(p) & {"peft", "trl", "transformers"}, p
