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


def test_the_cli_imports_only_the_job_that_runs():
    """`inteliplan plan` builds its parser without importing the data generator or the trainer."""
    import subprocess
    import sys

    code = ("import sys; from inteliplan.cli import build_parser; "
            "a = build_parser(['plan', 'bring me x']).parse_args(['plan', 'bring me x']); "
            "print(a.job, sorted({m.split('.')[0] for m in sys.modules} & {'datagen', 'train'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "plan []", out.stdout + out.stderr
