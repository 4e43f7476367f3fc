"""A sweep's live view in rerun: each point as it lands, so that a researcher watches the map
fill in (``record.sweep_view=true``, or ``record.mode=live`` on a sweep).

On the ``points`` timeline (the order in which points land), one entry per point and measure:

- two or more numeric swept axes: ``sweep/<measure>/<rest>`` coloured points on the grid of
  the two with the most values (``rest``: the other swept values, e.g. ``gravity_9.81``);
- one numeric axis: the measure against it, points and a line through them;
- ``sweep/log``: a line per point (its name, status and measures).

Each view shows every point landed up to the time cursor. The view is saved as ``sweep.rrd``
beside the table, and streamed to a viewer in live mode when one can be reached; without one
it goes on into the file alone. It never costs the sweep a point: a view that fails is
reported once and closed.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from pathlib import Path

from atpid.operating_point import RecordSettings

from .point import Point

log = logging.getLogger("atpid.sweep_view")

VIEW = "sweep.rrd"
TIMELINE = "points"
# measure -> (label, the colour scale's range, log scale): fixed ranges, so that a point's
# colour never changes as others land
MEASURES = {
    "h_opt": ("optimal height h_opt (m)", None, True),
    "efficiency_pct": ("damping efficiency d (%)", (0.0, 100.0), False),
    "reduction_pct": ("reduction against the closed damper (%)", (0.0, 100.0), False),
}
LINE_MAX = 2000  # a line through a 1-D sweep's points is redrawn per point up to this many


def _numeric(values: Sequence) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


class SweepView:
    """The view of one sweep; call it with the points that land (``execute.landing``s)."""

    def __init__(self, root: Path, points: Sequence[Point], varying: set[str], settings: RecordSettings):
        import rerun as rr
        import rerun.blueprint as rrb

        from atpid.recording import open_stream

        self.rr = rr
        values = {k: [p.parameters.get(k) for p in points] for k in sorted(varying)}
        values = {k: v for k, v in values.items() if len({repr(x) for x in v}) > 1}
        numeric = sorted((k for k, v in values.items() if _numeric(v)), key=lambda k: -len(set(values[k])))
        self.axes = numeric[:2]
        self.rest = [k for k in values if k not in self.axes]  # one series (or map) per their values
        self.log_axis = {k: min(values[k]) > 0 and max(values[k]) > 10 * min(values[k]) for k in self.axes}
        plant = points[0].spec.build_plant() if points else None
        self.h_range = (plant.closed_height, plant.max_height) if plant else (1e-3, 1.0)
        self.path = root / VIEW
        self.count = 0
        self.lines: dict[str, list[tuple[float, float]]] = {}
        self.failed = False
        views = [self._view(rrb, m) for m in MEASURES]
        layout = rrb.Blueprint(
            rrb.Vertical(
                rrb.Grid(*views), rrb.TextLogView(origin="sweep/log", name="points as they land"), row_shares=[4, 1]
            ),
            collapse_panels=True,
        )
        self.rec, self.where = open_stream(self.path, settings, name=f"sweep-{root.name}", layout=layout)
        for m in MEASURES:  # a 2-D view draws y downward (image coordinates): flipped, y is up
            self.rec.log(f"sweep/{m}", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        log.info(f"sweep view: {self.path} ({self.where}); {self._describe()}")

    def _describe(self) -> str:
        shown = " × ".join(("log10 " if self.log_axis[k] else "") + k for k in self.axes) or "the landing order"
        rest = f", one series per {', '.join(self.rest)}" if self.rest else ""
        return f"{shown} against h_opt, efficiency and reduction{rest}"

    def _view(self, rrb, measure: str):
        label = MEASURES[measure][0]
        name = label if len(self.axes) < 2 else f"{label} over {' × '.join(self.axes)}"
        everything = rrb.VisibleTimeRange(
            TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
        )
        return rrb.Spatial2DView(origin=f"sweep/{measure}", name=name, time_ranges=[everything])

    def _x(self, key: str, value: float) -> float:
        return math.log10(value) if self.log_axis[key] else value

    def _colour(self, measure: str, value: float) -> list[int]:
        from matplotlib import colormaps

        _, span, logarithmic = MEASURES[measure]
        lo, hi = span or self.h_range
        if logarithmic:
            value, lo, hi = (math.log10(max(x, 1e-12)) for x in (value, lo, hi))
        share = min(1.0, max(0.0, (value - lo) / (hi - lo)))
        return [int(255 * c) for c in colormaps["viridis"](share)[:3]]

    def __call__(self, landed: list[dict]) -> None:
        if self.failed:
            return
        try:
            for point in landed:
                self._add(point)
        except Exception as exc:  # noqa: BLE001 (the view never costs the sweep a point)
            self.failed = True
            log.warning(f"sweep view: stopped ({type(exc).__name__}: {exc}); the sweep goes on")

    def _add(self, point: dict) -> None:
        rr = self.rr
        self.count += 1
        self.rec.set_time(TIMELINE, sequence=self.count)
        series = "_".join(f"{k}_{point.get(k)}" for k in self.rest) or "all"
        part = rr.escape_entity_path_part(series)
        measures = {m: point.get(m) for m in MEASURES if isinstance(point.get(m), float)}
        text = ", ".join(f"{m} = {v:.4g}" for m, v in measures.items())
        level = "INFO" if point["status"] == "ok" else "WARN"
        self.rec.log("sweep/log", rr.TextLog(f"{point['job']}: {point['status']} {text}".strip(), level=level))
        if len(self.axes) == 2:
            x, y = (self._x(k, point[k]) for k in self.axes)
            for m, v in measures.items():
                label = f"{point['job']}: {m} = {v:.4g}"
                dots = rr.Points2D([[x, y]], colors=[self._colour(m, v)], radii=[-6.0], labels=[label])
                self.rec.log(f"sweep/{m}/{part}", dots)
            return
        x = self._x(self.axes[0], point[self.axes[0]]) if self.axes else float(self.count)
        for m, v in measures.items():
            self.rec.log(f"sweep/{m}/{part}", rr.Points2D([[x, v]], radii=[-4.0], labels=[f"{point['job']}: {v:.4g}"]))
            line = self.lines.setdefault(f"{m}/{part}", [])
            line.append((x, v))
            if len(line) <= LINE_MAX:  # static: the newest line replaces the last, whatever the cursor
                self.rec.log(f"sweep/{m}/{part}/line", rr.LineStrips2D([sorted(line)]), static=True)
        self.rec.flush()

    def close(self) -> None:
        try:
            self.rec.flush()
            self.rec.disconnect()
        except Exception as exc:  # noqa: BLE001
            log.warning(f"sweep view: could not be closed whole ({exc})")
        log.info(f"sweep view: {self.count} points in {self.path}")
