"""Make `import torchvision` work beside the CPU torch (lerobot and transformers import it).

PyPI's Linux torchvision wheels are CUDA builds whose compiled ops link CUDA parts of torch; beside
a CPU torch that library does not load, and `import torchvision` then fails registering fake
kernels for `nms` and `qnms`, ops that do not exist ("operator torchvision::nms does not exist").
Where the library does not load, the two ops' schemas are defined (nothing here calls them);
where it loads, nothing is done. Call this before torchvision is first imported, or, where code
that is not ours imports it (lerobot's console scripts in .venv-lerobot), let `install_import_hook`
call it: scripts/setup.sh --lerobot puts a .pth file into that venv that installs the hook at
start-up, so `lerobot-train` works as installed.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys

_KEEP = []  # the schema library: the definitions live as long as this object


def ensure_torchvision_ops() -> None:
    if "torchvision" in sys.modules or _KEEP:
        return
    try:
        spec = importlib.util.find_spec("torchvision")
    except (ImportError, ValueError):  # hidden (None in sys.modules) or broken: nothing to mend
        return
    if spec is None or spec.origin is None:
        return
    import torch

    folder = os.path.dirname(spec.origin)
    so = next((f for f in os.listdir(folder) if f.startswith("_C") and f.endswith(".so")), "_C.so")
    try:
        torch.ops.load_library(os.path.join(folder, so))
    except (OSError, RuntimeError):
        lib = torch.library.Library("torchvision", "DEF")
        for op in ("nms", "qnms"):
            lib.define(f"{op}(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
        _KEEP.append(lib)


class _FirstImport(importlib.abc.MetaPathFinder):
    """Runs `ensure_torchvision_ops` when torchvision is first looked for, then steps aside: it
    finds nothing itself, so the import goes on through the normal finders."""

    def find_spec(self, name, path=None, target=None):
        if name == "torchvision":
            sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _FirstImport)]
            ensure_torchvision_ops()
        return None


def install_import_hook() -> None:
    """Mend torchvision on its first import, whoever imports it (cheap: torch loads only then)."""
    if "torchvision" not in sys.modules and not any(isinstance(f, _FirstImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _FirstImport())
