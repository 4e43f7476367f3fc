"""A sweep's live view in rerun: each point as it lands, so that a researcher watches the map
fill in (``record.sweep_view=true``, or ``record.mode=live`` on a sweep).

On the ``points`` timeline (the order in which points land), one entry per point and measure:

- two or more numeric swept axes: ``sweep/<measure>/<rest>`` coloured points on the grid of
  the two with the most values (``rest``: the other swept values, e.g. ``gravity_9.81``);
- one numeric axis: the measure against it, points and a line through them;
- ``sweep/log``: a line per point (its name, status and measures).

Each panel draws its axes in a unit square, whatever the swept ranges (a log axis as such,
with its decades), and names a point on hover, not always. A measure gets its panel when its
first value lands: a sweep of closed loops shows no empty decision panel. Each view shows every
point landed up to the time cursor.

The view is streamed to a viewer in live mode when one can be reached, and ``sweep.rrd`` beside
the table is written whole (encoded in memory, then renamed into place) now and then and at the
end: a full disk is found when it is written, and a view that fails never costs the sweep a
point: it is reported once and closed.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from pathlib import Path

from atpid.operating_point import RecordSettings
from pipelines.engine.point import PlannedPoint

log = logging.getLogger("atpid.sweep_view")

VIEW = "sweep.rrd"
TIMELINE = "points"
# measure -> (label, the colour scale's range, log scale): fixed ranges, so that a point's
# colour never changes as others land
PANELS = {
    "h_opt": ("optimal height h_opt (m)", None, True),
    "efficiency_pct": ("damping efficiency d (%)", (0.0, 100.0), False),
    "reduction_pct": ("reduction against the closed damper (%)", (0.0, 100.0), False),
}
LINE_MAX = 2000  # a line through a 1-D sweep's points is redrawn per point up to this many
REWRITE_S = 30.0  # sweep.rrd is written again at most this often (and at the end)
TICK = 0.02  # tick length, in the unit square


def _numeric(values: Sequence) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


class Axis:
    """A swept value (or a measure) mapped onto [0, 1]: linear, or log10 where it spans a decade."""

    def __init__(self, name: str, lo: float, hi: float, logarithmic: bool):
        self.name, self.log = name, logarithmic and lo > 0
        self.lo, self.hi = (math.log10(lo), math.log10(hi)) if self.log else (lo, hi)
        if self.hi == self.lo:
            self.lo, self.hi = self.lo - 0.5, self.hi + 0.5

    @classmethod
    def of(cls, name: str, values: Sequence[float]) -> Axis:
        lo, hi = min(values), max(values)
        return cls(name, lo, hi, lo > 0 and hi > 10 * lo)

    def __call__(self, value: float) -> float:
        v = math.log10(max(value, 1e-300)) if self.log else value
        return (v - self.lo) / (self.hi - self.lo)

    def ticks(self) -> list[tuple[float, str]]:
        """(position, label) at each decade of a log axis, at five even values of a linear one."""
        if self.log:
            decades = range(math.ceil(self.lo - 1e-9), math.floor(self.hi + 1e-9) + 1)
            values = [10.0**d for d in decades] or [10**self.lo, 10**self.hi]
        else:
            values = [self.lo + i * (self.hi - self.lo) / 4 for i in range(5)]
        return [(self(v), f"{v:.3g}") for v in values]

    @property
    def title(self) -> str:
        return f"{self.name} (log)" if self.log else self.name


class SweepView:
    """The view of one sweep; call it with the points that land (``execute.landing``s)."""

    def __init__(self, root: Path, points: Sequence[PlannedPoint], varying: set[str], settings: RecordSettings):
        import rerun as rr
        import rerun.blueprint as rrb

        from atpid.recording import NoViewer, open_viewer

        self.rr, self.rrb = rr, rrb
        values = {k: [p.parameters.get(k) for p in points] for k in sorted(varying)}
        values = {k: v for k, v in values.items() if len({repr(x) for x in v}) > 1}
        numeric = sorted((k for k, v in values.items() if _numeric(v)), key=lambda k: -len(set(values[k])))
        self.axes = [Axis.of(k, values[k]) for k in numeric[:2]] or [
            Axis("landing order", 1, max(len(points), 2), False)
        ]
        self.rest = [k for k in values if k not in numeric[:2]]  # one series (or map) per their values
        plant = points[0].plant if points else None
        h_range = (plant.closed_height, plant.max_height) if plant else (1e-3, 1.0)
        self.scales = {
            m: Axis(label, *(span or h_range), logarithmic) for m, (label, span, logarithmic) in PANELS.items()
        }
        self.path = root / VIEW
        self.name = f"sweep-{root.name}"
        self.landed: list[dict] = []
        self.shown: list[str] = []  # the measures with a panel, in the order they first landed
        self.failed = False
        self.written_at = -math.inf
        self.write_s = 0.0
        self.live = None
        self.live_lines: dict[str, list] = {}
        if settings.mode == "live":
            try:
                self.live = open_viewer(settings, self.name, self._layout())
            except NoViewer as exc:
                log.warning(f"{exc}; the sweep view goes to {self.path} only")
        self.where = "live+file" if self.live is not None else "file"
        log.info(f"sweep view: {self.path} ({self.where}); {self._describe()}")

    def _describe(self) -> str:
        shown = " × ".join(a.title for a in self.axes)
        rest = f", one series per {', '.join(self.rest)}" if self.rest else ""
        return f"{shown} against h_opt, efficiency and reduction, as each lands{rest}"

    # --- the layout ---------------------------------------------------------------------------
    def _layout(self):
        rrb = self.rrb
        everything = rrb.VisibleTimeRange(
            TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
        )
        bounds = rrb.VisualBounds2D(x_range=[-0.25, 1.08], y_range=[-0.1, 1.22])
        views = [
            rrb.Spatial2DView(origin=f"sweep/{m}", name=self._title(m), time_ranges=[everything], visual_bounds=bounds)
            for m in self.shown
        ]
        log_view = rrb.TextLogView(origin="sweep/log", name="points as they land")
        body = rrb.Vertical(rrb.Grid(*views), log_view, row_shares=[4, 1]) if views else log_view
        return rrb.Blueprint(body, collapse_panels=True)

    def _title(self, measure: str) -> str:
        label = PANELS[measure][0]
        return f"{label} over {' × '.join(a.name for a in self.axes)}" if len(self.axes) == 2 else label

    def _frame(self, rec, measure: str) -> None:
        """The panel's axes, ticks and their labels (static; y is up: drawn as 1 - y)."""
        rr = self.rr
        x_axis = self.axes[0]
        y_axis = self.axes[1] if len(self.axes) == 2 else self.scales[measure]
        strips = [[[0, 1], [1, 1], [1, 0], [0, 0], [0, 1]]]
        strips += [[[p, 1], [p, 1 + TICK]] for p, _ in x_axis.ticks()]
        strips += [[[0, 1 - p], [-TICK, 1 - p]] for p, _ in y_axis.ticks()]
        grey = [150, 150, 150]
        rec.log(f"sweep/{measure}/axes", rr.LineStrips2D(strips, colors=[grey], radii=[-1.0]), static=True)
        where = [(p, 1.06) for p, _ in x_axis.ticks()] + [(-0.1, 1 - p) for p, _ in y_axis.ticks()]
        labels = [t for _, t in x_axis.ticks()] + [t for _, t in y_axis.ticks()]
        where += [(0.5, 1.15), (-0.18, -0.05)]
        labels += [x_axis.title, y_axis.title]
        ticks = rr.Points2D(where, labels=labels, show_labels=True, radii=[0.0], colors=[grey])
        rec.log(f"sweep/{measure}/axes/labels", ticks, static=True)

    # --- points -------------------------------------------------------------------------------
    def _colour(self, measure: str, value: float) -> list[int]:
        from matplotlib import colormaps

        share = min(1.0, max(0.0, self.scales[measure](value)))
        return [int(255 * c) for c in colormaps["viridis"](share)[:3]]

    def __call__(self, landed: list[dict]) -> None:
        if self.failed:
            return
        try:
            new = [m for p in landed for m in PANELS if isinstance(p.get(m), float) and m not in self.shown]
            for m in dict.fromkeys(new):
                self.shown.append(m)
                if self.live is not None:
                    self._frame(self.live, m)
            if new and self.live is not None:
                self.live.send_blueprint(self._layout())
            for point in landed:
                kept = {k: point.get(k) for k in ("job", "status", *PANELS, *(a.name for a in self.axes), *self.rest)}
                self.landed.append(kept)
                if self.live is not None:
                    self._add(self.live, len(self.landed), kept, self.live_lines)
            if self.live is not None:
                self.live.flush()
            if time.monotonic() - self.written_at > max(REWRITE_S, 10 * self.write_s):
                self._write()
        except Exception as exc:  # noqa: BLE001 (the view never costs the sweep a point)
            self._stop(exc)

    def _stop(self, exc: Exception) -> None:
        self.failed = True
        log.warning(f"sweep view: stopped ({type(exc).__name__}: {exc}); the sweep goes on")

    def _add(self, rec, count: int, point: dict, lines: dict[str, list]) -> None:
        rr = self.rr
        rec.set_time(TIMELINE, sequence=count)
        series = "_".join(f"{k}_{point.get(k)}" for k in self.rest) or "all"
        part = rr.escape_entity_path_part(series)
        measures = {m: point[m] for m in self.shown if isinstance(point.get(m), float)}
        text = ", ".join(f"{m} = {v:.4g}" for m, v in measures.items())
        level = "INFO" if point["status"] == "ok" else "WARN"
        rec.log("sweep/log", rr.TextLog(f"{point['job']}: {point['status']} {text}".strip(), level=level))
        x_axis = self.axes[0]
        x = x_axis(point[x_axis.name]) if x_axis.name in point else x_axis(count)
        for m, v in measures.items():
            label = f"{point['job']}: {m} = {v:.4g}"
            y = self.axes[1](point[self.axes[1].name]) if len(self.axes) == 2 else self.scales[m](v)
            dots = rr.Points2D(
                [[x, 1 - y]], colors=[self._colour(m, v)], radii=[-6.0], labels=[label], show_labels=False
            )
            rec.log(f"sweep/{m}/{part}", dots)
            if len(self.axes) == 1:
                line = lines.setdefault(f"{m}/{part}", [])
                line.append((x, 1 - y))
                if len(line) <= LINE_MAX:  # static: the newest line replaces the last, whatever the cursor
                    rec.log(f"sweep/{m}/{part}/line", rr.LineStrips2D([sorted(line)]), static=True)

    def _replay(self, rec) -> None:
        for m in self.shown:
            self._frame(rec, m)
        lines: dict[str, list] = {}
        for count, point in enumerate(self.landed, 1):
            self._add(rec, count, point, lines)

    def _write(self) -> None:
        from atpid.recording import write_recording

        start = time.monotonic()
        write_recording(self.path, self._replay, self.name, self._layout())
        self.written_at = time.monotonic()
        self.write_s = self.written_at - start

    def close(self) -> None:
        try:
            if not self.failed:
                self._write()
        except Exception as exc:  # noqa: BLE001
            self._stop(exc)
        finally:
            if self.live is not None:
                self.live.disconnect()
        if not self.failed:
            log.info(f"sweep view: {len(self.landed)} point{'s' * (len(self.landed) != 1)} in {self.path}")
