"""Hydra sweeper plugin of atpid (Hydra finds sweepers only in the hydra_plugins package).

Hydra's basic sweeper, with every point's values checked before the first job starts.
"""

from __future__ import annotations

from collections.abc import Sequence

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.errors import HydraException


class ValidatingSweeper(BasicSweeper):
    """Composes each job's config (as Hydra's own check does, which this replaces) and runs
    atpid's range checks on it, so a bad value anywhere in the sweep stops it before any
    simulation."""

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        from pipelines.config import to_point

        loader = self.hydra_context.config_loader
        for overrides in batch:
            cfg = loader.load_sweep_config(master_config=self.config, sweep_overrides=list(overrides))
            try:
                to_point(cfg)
            except ValueError as exc:
                raise HydraException(f"invalid sweep point [{' '.join(overrides)}]: {exc}") from None
