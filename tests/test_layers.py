"""The runtime ships onboard alone: it must never import datagen, train or the evaluation."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


FOLDERS = ("runtime", "datagen", "train", "evaluation", "robot_templates")  # installed as inteliplan.<folder>


def _imports(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


def imported_modules(path: Path) -> set[str]:
    """The top-level packages a file imports; for the project's own, the folder
    (`inteliplan.runtime.x` -> `runtime`)."""
    names = set()
    for dotted in _imports(path):
        parts = dotted.split(".")
        names.add(parts[1] if parts[0] == "inteliplan" and len(parts) > 1 and parts[1] in FOLDERS else parts[0])
    return names


def test_the_folders_are_imported_as_inteliplan_subpackages():
    """`import runtime` would find the folder from the repository root only, and then a second
    copy of every module beside the installed `inteliplan.runtime` one."""
    offenders = {}
    for p in [*ROOT.glob("*.py"), *(f for d in (*FOLDERS, "inteliplan", "tests", "bench", "scripts")
                                    for f in (ROOT / d).rglob("*.py"))]:
        bare = [m for m in _imports(p) if m.split(".")[0] in FOLDERS]
        if bare:
            offenders[str(p.relative_to(ROOT))] = bare
    assert not offenders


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
        parts = parts[:-1] if parts[-1] == "__init__" else parts
        return ".".join(parts if parts[0] == "inteliplan" else ["inteliplan", *parts])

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


def test_the_decoder_knows_no_domain():
    """`runtime/llm/` takes its rules as a `PlanRules` object: it imports nothing of the contract,
    the skills or the templates."""
    domain = {"inteliplan.runtime.contract", "inteliplan.runtime.skills", "inteliplan.runtime.template",
              "inteliplan.runtime.language"}
    for p in (ROOT / "runtime" / "llm").rglob("*.py"):
        assert not {m for m in _imports(p) if any(m == d or m.startswith(d + ".") for d in domain)}, p
