"""CPU threads for the planner: as many as the cores this process may run on, and none spinning.

On an onboard computer the planner shares its cores with perception and control. OpenMP's
worker threads spin while they wait for work by default; on cores that other processes need,
they burn the time slices the work itself would use. `quiet_openmp` must run before torch is
imported (the OpenMP runtime reads these once, when it loads).
"""

from __future__ import annotations

import os

# libgomp (torch's OpenMP here) and Intel's OpenMP: a waiting thread sleeps instead of spinning.
PASSIVE = {"OMP_WAIT_POLICY": "PASSIVE", "GOMP_SPINCOUNT": "0", "KMP_BLOCKTIME": "0"}


def quiet_openmp(policy: str = "passive") -> None:
    """Set the OpenMP wait policy for this process, unless the user set it already."""
    if policy not in ("passive", "active"):
        raise ValueError(f"policy: expected passive or active, got {policy!r}")
    if policy == "passive":
        for key, value in PASSIVE.items():
            os.environ.setdefault(key, value)
    else:
        os.environ.setdefault("OMP_WAIT_POLICY", "ACTIVE")


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask), not all the machine has."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
