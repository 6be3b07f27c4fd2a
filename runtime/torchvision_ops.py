"""Make `import torchvision` work beside the CPU torch (lerobot and transformers import it).

PyPI's Linux torchvision wheels are CUDA builds whose compiled ops link CUDA parts of torch; beside
a CPU torch that library does not load, and `import torchvision` then fails registering fake
kernels for `nms` and `qnms`, ops that do not exist ("operator torchvision::nms does not exist").
Where the library does not load, the two ops' schemas are defined (nothing here calls them);
where it loads, nothing is done. Call this before torchvision is first imported.
"""

from __future__ import annotations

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
