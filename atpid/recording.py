"""Rerun recordings of grain, walls and beam (the paper's Figs. 18-23 as a moving picture).

On the ``sim_time`` timeline (s):

- ``plot/beam`` x_s, which is also the floor (it rides on the beam tip), ``plot/ceiling``
  x_s + h, ``plot/grain`` (its bottom and top), ``plot/height`` h, ``plot/base`` the base
  motion u, ``plot/impacts`` a marker at each impact;
- ``world/`` the container's floor and ceiling, the grain as a sphere of its radius, the beam
  tip and the base (z up, metres);
- ``events/impacts`` and ``events/commands`` as text log entries.

Bulk arrays go out with ``send_columns``; styling is logged once as static; each run has its
own ``RecordingStream`` and a default blueprint with the plots and the spatial view side by side.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import os
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from atpid.files import write_atomically
from atpid.model.plant import Plant
from atpid.model.trajectory import Trajectory
from atpid.operating_point import RecordSettings

log = logging.getLogger(__name__)

TIMELINE = "sim_time"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
CONTAINER_HALF_WIDTH = 0.03  # m, drawn size of the container's plates
BEAM_DRAWN = 0.15  # m, the beam's drawn length (a schematic: the container is the view's subject)


@functools.cache
def blueprint() -> rrb.Blueprint:
    """Plots (with the event log below) beside the spatial view (built once)."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plot", name="beam, walls and grain (m)"),
                rrb.TextLogView(origin="events", name="impacts and commands"),
                row_shares=[3, 1],
            ),
            # framed on the container and following its floor: the beam's arrow would otherwise
            # set the scale, leaving the plates a few pixels wide on an empty grid
            rrb.Spatial3DView(
                origin="world",
                name="container",
                line_grid=rrb.LineGrid3D(visible=False),
                eye_controls=rrb.EyeControls3D(
                    position=[0.35, -0.55, 0.25],
                    look_target=[0.0, 0.0, 0.15],
                    eye_up=[0.0, 0.0, 1.0],
                    tracking_entity="world/container/floor",
                ),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _port_open(url: str, timeout: float = 0.5) -> bool:
    parsed = urlparse(url.replace("rerun+", ""))
    try:
        with socket.create_connection((parsed.hostname or "127.0.0.1", parsed.port or 9876), timeout=timeout):
            return True
    except OSError:
        return False


class NoViewer(ValueError):
    """Live mode found no viewer to stream to."""


def _new_stream(name: str) -> rr.RecordingStream:
    """A recording stream of its own (never the global one), on the simulated timeline only."""
    rec = rr.RecordingStream("atpid", recording_id=f"{name}-{time.time_ns()}")
    rec.disable_timeline("log_time")
    rec.disable_timeline("log_tick")
    return rec


def _viewer_url(settings: RecordSettings) -> str | None:
    """The url of a viewer that live mode can reach: ``connect_url``, or a viewer on the
    default port (one is spawned where there is a display and none runs); None if none."""
    url = settings.connect_url or DEFAULT_URL
    if not settings.connect_url and not _port_open(url):
        if (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and shutil.which("rerun"):
            _new_stream("spawn").spawn(connect=False)
            for _ in range(20):
                if _port_open(url):
                    break
                time.sleep(0.1)
    return url if _port_open(url) else None


def open_viewer(
    settings: RecordSettings, name: str = "atpid", layout: rrb.Blueprint | None = None
) -> rr.RecordingStream:
    """A recording stream to the viewer that live mode reaches (``connect_url``, or one on the
    default port, spawned where there is a display and none runs); ``NoViewer`` if none."""
    url = _viewer_url(settings)
    if url is None:
        where = settings.connect_url or DEFAULT_URL
        raise NoViewer(f"record.mode=live: no rerun viewer at {where} (none running, none could be spawned)")
    rec = _new_stream(name)
    rec.set_sinks(rr.GrpcSink(url), default_blueprint=layout or blueprint())
    return rec


def write_recording(
    path: Path, fill: Callable[[rr.RecordingStream], None], name: str = "atpid", layout: rrb.Blueprint | None = None
) -> Path:
    """Encode a recording in memory (``fill`` logs into the stream it is given) and write it
    whole: a full disk or a read-only folder raises ``OSError`` at once and leaves no part of a
    file, where rerun's own file sink would wait forever at close."""
    rec = _new_stream(name)
    memory = rec.memory_recording()
    rec.send_blueprint(layout or blueprint())
    fill(rec)
    rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    write_atomically(path, memory.drain_as_bytes())
    return path


@functools.cache
def _static_items(grain_radius: float) -> tuple[tuple[str, object], ...]:
    """Styling and geometry that do not change, built once per grain size (building the
    archetypes converts them to Arrow, which costs more than sending them)."""
    series = {
        "plot/beam": ([40, 40, 40], "beam tip x_s = floor"),
        "plot/ceiling": ([214, 39, 40], "ceiling x_s + h"),
        "plot/height": ([148, 103, 189], "height h"),
        "plot/base": ([150, 150, 150], "base u"),
    }
    items = [
        (path, rr.SeriesLines(colors=[color], names=[name], widths=[1.5])) for path, (color, name) in series.items()
    ]
    items += [
        ("plot/grain", rr.SeriesLines(colors=[[44, 160, 44], [23, 190, 207]], names=["grain bottom", "grain top"])),
        ("plot/impacts", rr.SeriesPoints(colors=[[255, 127, 14]], names=["impact"], marker_sizes=[3.0])),
        ("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP),
    ]
    plate = [CONTAINER_HALF_WIDTH, CONTAINER_HALF_WIDTH, 0.001]
    for wall, color in (("floor", [31, 119, 180]), ("ceiling", [214, 39, 40])):
        box = rr.Boxes3D.from_fields(half_sizes=[plate], colors=[color], fill_mode="solid")
        items.append((f"world/container/{wall}", box))
    r = grain_radius
    items += [
        ("world/grain", rr.Ellipsoids3D.from_fields(half_sizes=[[r, r, r]], colors=[[44, 160, 44]], fill_mode="solid")),
        ("world/beam", rr.Arrows3D.from_fields(colors=[[40, 40, 40]], radii=[0.002])),
    ]
    return tuple(items)


def log_static(rec: rr.RecordingStream, plant: Plant) -> None:
    """Styling and geometry that do not change: logged once."""
    for path, archetype in _static_items(plant.grain_radius):
        rec.log(path, archetype, static=True)


SAMPLED = ("t", "x_s", "x_g", "h", "u")


def samples(run: Trajectory, rate: float) -> dict[str, np.ndarray]:
    """A run's time series at ``rate`` Hz: time, beam tip, grain bottom, height, base motion."""
    sampled = run.resample(rate)
    return dict(zip(SAMPLED, (sampled.t, sampled.x_s, sampled.x_g, sampled.h, run.base_motion(sampled.t)), strict=True))


def log_trajectory(rec: rr.RecordingStream, run: Trajectory, rate: float) -> int:
    """Send a run's samples at ``rate`` Hz as columns; returns the number of samples."""
    return log_samples(rec, samples(run, rate), run.plant.grain_radius)


def log_samples(rec: rr.RecordingStream, s: dict[str, np.ndarray], grain_radius: float) -> int:
    """Send sampled series (``samples``) as one chunk per entity; returns the number of samples."""
    t, x_s, x_g, h, u = (s[k] for k in SAMPLED)
    if len(t) == 0:
        return 0
    r = grain_radius
    times = [rr.TimeColumn(TIMELINE, duration=t)]
    for path, values in (
        ("plot/beam", x_s),
        ("plot/ceiling", x_s + h),
        ("plot/height", h),
        ("plot/base", u),
    ):
        rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=values))
    grain = np.column_stack([x_g, x_g + 2 * r]).ravel()
    rec.send_columns("plot/grain", indexes=times, columns=rr.Scalars.columns(scalars=grain).partition([2] * len(t)))
    zeros = np.zeros_like(t)
    rec.send_columns(
        "world/container/floor", indexes=times, columns=rr.Boxes3D.columns(centers=np.c_[zeros, zeros, x_s])
    )
    rec.send_columns(
        "world/container/ceiling", indexes=times, columns=rr.Boxes3D.columns(centers=np.c_[zeros, zeros, x_s + h])
    )
    rec.send_columns(
        "world/grain", indexes=times, columns=rr.Ellipsoids3D.columns(centers=np.c_[zeros, zeros, x_g + r])
    )
    # the beam as an arrow from its clamped base (moving with u) to its tip
    rec.send_columns(
        "world/beam",
        indexes=times,
        columns=rr.Arrows3D.columns(
            origins=np.c_[zeros - BEAM_DRAWN, zeros, u], vectors=np.c_[zeros + BEAM_DRAWN, zeros, x_s - u]
        ),
    )
    return len(t)


def log_impacts(rec: rr.RecordingStream, run: Trajectory) -> None:
    impacts = run.impacts
    if impacts.empty:
        return
    t = impacts.t.to_numpy()
    times = [rr.TimeColumn(TIMELINE, duration=t)]
    rec.send_columns("plot/impacts", indexes=times, columns=rr.Scalars.columns(scalars=run.at(t)[:, 0]))
    text = [
        f"{w} impact at {v:.3f} m/s (grain {g:+.3f}, wall {s:+.3f} m/s)"
        for w, v, g, s in zip(
            impacts.wall, impacts.approach_speed, impacts.grain_velocity, impacts.wall_velocity, strict=True
        )
    ]
    rec.send_columns("events/impacts", indexes=times, columns=rr.TextLog.columns(text=text, level=["INFO"] * len(t)))


def log_commands(rec: rr.RecordingStream, commands: pd.DataFrame) -> None:
    if commands is None or commands.empty:
        return
    t = commands.t_apply.to_numpy(float)
    text = [
        f"ceiling -> {h:.4f} m ({reason}; computed in {1e3 * c:.1f} ms)"
        for h, reason, c in zip(commands.height, commands.reason, commands.compute_s, strict=True)
    ]
    rec.send_columns(
        "events/commands",
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=rr.TextLog.columns(text=text, level=["INFO"] * len(t)),
    )


def record(
    run: Trajectory,
    path: Path | str | None,
    *,
    settings: RecordSettings = RecordSettings(rerun=True),
    commands: pd.DataFrame | None = None,
) -> Path | None:
    """Write (or stream) a recording of a run; returns the file's path.

    Parameters
    ----------
    run : Trajectory
        An open- or closed-loop run (``ClosedLoopRun.trajectory``).
    path : path of the ``.rrd`` file (None: live only).
    commands : DataFrame, optional
        Height commands (``ClosedLoopRun.commands``), logged as text entries.
    """
    path = None if path is None else Path(path)
    if settings.mode == "live":
        try:
            live = open_viewer(settings)
        except NoViewer as exc:
            if path is None:
                raise
            log.warning(f"{exc}; recording to {path} only")
        else:
            _log_run(live, run, settings.rate, commands)
            live.flush(timeout_sec=FLUSH_TIMEOUT_S)
            live.disconnect()
    if path is None:
        return None
    return write_recording(path, lambda rec: _log_run(rec, run, settings.rate, commands))


def _log_run(rec: rr.RecordingStream, run: Trajectory, rate: float, commands: pd.DataFrame | None) -> None:
    log_static(rec, run.plant)
    log_trajectory(rec, run, rate)
    log_impacts(rec, run)
    log_commands(rec, commands)


FLUSH_TIMEOUT_S = 60.0  # encoding a recording in memory takes well under a second


class LiveRecorder:
    """Streams a closed-loop run as it unfolds, in batches of ``settings.live_batch`` s of
    simulated time (one chunk per series and batch), to a viewer; the file (``path``) is
    written whole at the end, as ``record`` writes it. Where no viewer can be reached, only the
    file is written (``where`` says which).

    Pass ``on_tick`` to ``run_closed_loop``; ``close`` sends the rest, the impacts and the
    commands at the end.
    """

    def __init__(self, plant: Plant, path: Path | None, settings: RecordSettings):
        self.settings, self.path = settings, None if path is None else Path(path)
        self.rec: rr.RecordingStream | None = None
        try:
            self.rec = open_viewer(settings)  # the viewer alone: the file is written at the end
            self.where = "live+file" if self.path is not None else "live"
        except NoViewer as exc:
            if self.path is None:
                raise ValueError(f"{exc}; live mode without a viewer needs a file to fall back to") from None
            log.warning(f"{exc}; recording to {self.path} only")
            self.where = "file"
        self.radius = plant.grain_radius
        self.pending: list[dict[str, np.ndarray]] = []
        self.t_sent = 0.0
        if self.rec is not None:
            log_static(self.rec, plant)

    def on_tick(self, t: float, segment: Trajectory, commands: list) -> None:
        if self.rec is None:
            return
        self.pending.append(samples(segment, self.settings.rate))
        if t - self.t_sent >= self.settings.live_batch - 1e-9:
            self.send()
            self.t_sent = t

    def send(self) -> None:
        """Send what the ticks since the last batch produced, as one batch, and flush."""
        if self.pending:
            batch = {k: np.concatenate([p[k] for p in self.pending]) for k in SAMPLED}
            log_samples(self.rec, batch, self.radius)
            self.pending = []
        self.rec.flush()

    def close(self, run: Trajectory, commands: pd.DataFrame | None) -> Path | None:
        if self.rec is not None:
            self.send()
            log_impacts(self.rec, run)
            log_commands(self.rec, commands)
            self.rec.flush()
            self.rec.disconnect()
        if self.path is not None:
            record(run, self.path, settings=dataclasses.replace(self.settings, mode="file"), commands=commands)
        return self.path
