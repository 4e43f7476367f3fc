"""Rerun recordings of grain, walls and beam.

Settings first; the recording functions follow below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RecordSettings:
    """What to record (the ``record`` config group).

    rerun : write a rerun recording of the job (``recording.rrd`` in its folder).
    mode : ``file`` (save) or ``live`` (stream to a viewer, spawned or connected, and save).
    rate : samples per second of the recorded time series (decimation of the dense output).
    connect_url : viewer to connect to in live mode; empty spawns a local viewer.
    """

    rerun: bool = False
    mode: str = "file"
    rate: float = 500.0
    connect_url: str = ""

    def __post_init__(self) -> None:
        if self.mode not in ("file", "live"):
            raise ValueError(f"record.mode={self.mode!r}: must be 'file' or 'live'")
        if not (isinstance(self.rate, (int, float)) and math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"record.rate={self.rate!r}: must be a finite number > 0")
