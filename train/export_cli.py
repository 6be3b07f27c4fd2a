"""`inteliplan export` (a separate module so the CLI table stays one job per module)."""

from inteliplan.train.cli import add_export_arguments as add_arguments
from inteliplan.train.cli import run_export as run

__all__ = ["add_arguments", "run"]
