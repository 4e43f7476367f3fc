"""Hydra sweeper plugin of atpid (Hydra finds sweepers only in the hydra_plugins package).

Hydra's basic sweeper, with every point's values checked before the first job starts.
"""

from __future__ import annotations

from collections.abc import Sequence

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException


class ValidatingSweeper(BasicSweeper):
    """Checks every point of the sweep, as composed config and against atpid's range checks,
    so that a bad value anywhere stops the sweep before any simulation.

    This replaces Hydra's own check, which composes each point from scratch (~0.1 s a point):
    points that differ from an already composed one only in plain ``key=value`` overrides are
    checked by setting those values on a copy of it, where the typed schema still rejects
    unknown keys and wrong types. Config-group choices, additions and deletions are composed.
    """

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        from pipelines.config import to_point

        loader = self.hydra_context.config_loader
        parser = OverridesParser.create(config_loader=loader)
        composed = {}  # structural overrides and plain keys -> a composed point
        for overrides in batch:
            parsed = parser.parse_overrides(list(overrides))
            plain = [
                o
                for o in parsed
                if not (o.is_add() or o.is_delete() or o.is_force_add() or "/" in o.key_or_group)
                and not loader.repository.group_exists(o.key_or_group)
            ]
            structural = tuple(o.input_line for o in parsed if o not in plain)
            key = (structural, tuple(o.key_or_group for o in plain))
            where = f"invalid sweep point [{' '.join(overrides)}]"
            if key not in composed:
                composed[key] = cfg = loader.load_sweep_config(
                    master_config=self.config, sweep_overrides=list(overrides)
                )
            else:
                cfg = composed[key].copy()
                for o in plain:
                    try:
                        OmegaConf.update(cfg, o.key_or_group, o.value(), merge=False)
                    except OmegaConfBaseException as exc:
                        raise HydraException(f"{where}: {o.key_or_group}={o.value()!r}: {exc}") from None
            try:
                to_point(cfg)
            except ValueError as exc:
                raise HydraException(f"{where}: {exc}") from None
        # every point is valid: compile once here, before the launcher fans the jobs out
        from pipelines.warmup import compile_kernels

        compile_kernels()
