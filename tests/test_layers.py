"""The runtime ships onboard alone: it must never import datagen, train or the evaluation."""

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


def test_runtime_never_imports_datagen_train_or_evaluation():
    offenders = {str(p.relative_to(ROOT)): imported_modules(p) & {"datagen", "train", "evaluation"}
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


def _module_graph() -> dict[str, set[str]]:
    """Each product module's imports of other product modules, function-level ones included."""
    def name(p: Path) -> str:
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    mods = {name(p): p for pkg in ("runtime", "datagen", "train", "evaluation", "inteliplan")
            for p in (ROOT / pkg).rglob("*.py")}

    def resolve(dotted: str) -> str | None:
        while dotted and dotted not in mods:
            dotted = dotted.rpartition(".")[0]
        return dotted or None

    graph = {}
    for m, p in mods.items():
        deps = set()
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Import):
                deps |= {resolve(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                deps |= {resolve(f"{node.module}.{a.name}") for a in node.names}
        graph[m] = {d for d in deps if d and d != m}
    return graph


def test_no_import_circles():
    graph = _module_graph()
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            assert state.get(d) != 1, " -> ".join([*path[path.index(d):], m, d]) if d in path else (m, d)
            if d not in state:
                visit(d, [*path, m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
    assert len(graph) > 50  # the walk saw the packages
