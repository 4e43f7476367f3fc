"""One job = one operating point; with -m, a sweep of them.

    python -m pipelines.sweep grain_mass=0.1,0.2,0.3 -m
    python -m pipelines.sweep +experiment=amplitude_sensitivity -m
    python -m pipelines.sweep control_mode=fixed height=0.39        # a single run

Results: each job's row and traces as Parquet in its folder, merged at the end into
``data/sweeps/<name>/results.parquet``. A re-run into the same folder skips points done.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import sys
import threading
import time
from pathlib import Path

import hydra
import pandas as pd
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from atpid.operating_point import OperatingPoint, PointResult, run_point
from hydra_plugins.atpid_sweeper import SWEEP_PID

from .config import register, to_point
from .results import (
    RESULT,
    CorruptFile,
    check_job,
    code_revision,
    config_hash,
    package_version,
    pid_alive,
    read_metadata,
    remove_stale_temporaries,
    set_aside,
    source_hash,
    summary_line,
    swept_columns,
    write_table,
)
from .warmup import compile_kernels

log = logging.getLogger("atpid.sweep")

register()
if not OmegaConf.has_resolver("job_dir"):
    # A job's folder is named by its overrides ("default" when there are none).
    OmegaConf.register_new_resolver("job_dir", lambda overrides: overrides.replace("/", "_") or "default")


def reusable_row(job_dir: Path, key: str, policy: str) -> dict | None:
    """The job's stored row if resume may keep it: same config, not failed, and computed by
    the same code (``resume=same_code``) or by any code (``resume=reuse_stale``; the merged
    table marks such rows ``stale``). ``resume=never`` recomputes every point."""
    path = job_dir / RESULT
    if policy == "never" or not path.exists():
        return None
    try:
        row = check_job(job_dir).iloc[0].to_dict()  # the row, its traces and recording read back whole
    except CorruptFile as exc:
        set_aside(exc.path)
        log.warning(f"{job_dir.name}: corrupt job file moved aside, recomputing: {exc}")
        return None
    meta = read_metadata(path)
    if meta.get("config_hash") != key:
        return None
    if row["status"] == "failed":
        return None
    if meta.get("source_hash") == source_hash():
        log.info(f"{job_dir.name}: done already, skipped")
        return row
    if policy == "reuse_stale":
        log.info(f"{job_dir.name}: done by other code (source {meta.get('source_hash')}), kept: resume=reuse_stale")
        return row
    log.info(f"{job_dir.name}: computed by other code (source {meta.get('source_hash')}), recomputing")
    return None


def write_job(job_dir: Path, result: PointResult, key: str, cfg: DictConfig) -> None:
    """Traces first, the row last: a row on disk means the job's outputs are complete. A trace
    that cannot be written (a full disk) is named in the row's ``trace_error``; the row is
    still written, and lists only the traces that are there."""
    code = {"source_hash": source_hash(), "revision": code_revision(), "atpid_version": package_version()}
    written, errors = [], []
    for name, frame in result.traces.items():
        try:
            meta = {"trace": name, "config_hash": key, **code}
            write_table(frame, job_dir / "traces" / f"{name}.parquet", meta, name)
            written.append(name)
        except OSError as exc:
            errors.append(f"{name}: {exc}")
    row = {**result.row, "config_hash": key, **code, "finished": pd.Timestamp.now(tz="UTC")}
    row["trace_error"] = "; ".join(errors) or None
    write_table(
        pd.DataFrame([row]),
        job_dir / RESULT,
        {"config_hash": key, **code, "traces": json.dumps(written), "config": OmegaConf.to_yaml(cfg, resolve=True)},
    )


class Recording:
    """The job's rerun recording: streamed in live mode, else written at the end.

    A recording never costs the job its result: a live viewer that cannot be reached or drops
    the connection ends the streaming (the file is then written at the end), and a file that
    cannot be written is reported in the row's ``recording_error`` beside the kept result.
    """

    def __init__(self, point: OperatingPoint, job_dir: Path):
        self.settings = point.extra["record"]
        self.path = job_dir / "recording.rrd"
        self.live = None
        self.error: str | None = None
        if self.settings.mode == "live":
            try:
                from atpid.recording import LiveRecorder  # rerun is a heavy import: only for recorded jobs

                self.live = LiveRecorder(point.build_plant(), self.path, self.settings)
            except Exception as exc:  # noqa: BLE001 (whatever the viewer or the sink raised)
                self.fail("live streaming", exc)
            else:
                point.extra["on_tick"] = self.on_tick

    def fail(self, what: str, exc: Exception) -> None:
        message = f"{what}: {type(exc).__name__}: {' '.join(str(exc).split())}"
        self.error = self.error or message
        log.warning(f"recording: {message}; the result is kept")

    def on_tick(self, t, segment, commands) -> None:
        if self.live is None:
            return
        try:
            self.live.on_tick(t, segment, commands)
        except Exception as exc:  # noqa: BLE001
            self.fail("live streaming", exc)
            self.live = None  # the file is written whole at the end instead

    def finish(self, result: PointResult) -> None:
        from dataclasses import replace

        from atpid.recording import record

        if result.trajectory is None:
            return
        try:
            if self.live is not None:
                self.live.close(result.trajectory, result.events)
            else:
                settings = replace(self.settings, mode="file")
                record(result.trajectory, self.path, settings=settings, commands=result.events)
            result.row["recording"] = str(self.path)
        except Exception as exc:  # noqa: BLE001 (a full disk, a folder in the file's place, memory)
            self.fail("recording file", exc)
        result.row["recording_error"] = self.error


class ProgressBar:
    """A bar over simulated time for a closed-loop job, on a terminal only (tqdm's own test)."""

    def __init__(self, point: OperatingPoint, label: str):
        self.point, self.label = point, label
        self.bar = None

    def __enter__(self):
        inner = self.point.extra.get("on_tick")
        self.bar = tqdm(
            total=self.point.extra["control"].duration,
            desc=self.label,
            unit="s sim",
            disable=None,
            leave=False,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s sim",
        )

        def on_tick(t, segment, commands):
            self.bar.update(t - self.bar.n)
            if inner is not None:
                inner(t, segment, commands)

        self.point.extra["on_tick"] = on_tick
        return self

    def __exit__(self, *exc):
        self.bar.close()


def watch_sweep() -> None:
    """In a sweep's worker process: exit when the sweep's main process is gone (SIGKILL or
    SIGTERM of it leaves the workers orphaned, and they would go on computing and writing)."""
    global _watching
    pid, _, host = os.environ.get(SWEEP_PID, "0@").partition("@")
    pid = int(pid or 0)
    # a job in the sweep's own process, or on another machine (a cluster node), has no parent to watch
    if _watching or pid in (0, os.getpid()) or host != socket.gethostname():
        return
    _watching = True

    def watch() -> None:
        while pid_alive(pid):
            time.sleep(WATCH_S)
        os._exit(1)  # at once: the main process, and whoever would merge, is gone

    threading.Thread(target=watch, name="watch-sweep", daemon=True).start()


_watching = False
WATCH_S = 0.5


class Claim:
    """A job folder claimed by one process while it computes (``.claim`` holds its pid), so that
    two sweeps into one name do not compute the same point twice. A claim whose process is gone
    is taken over."""

    def __init__(self, job_dir: Path):
        self.path = job_dir / ".claim"

    def take(self) -> int | None:
        """Claim the folder; None when taken, else the pid of the live process that holds it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                try:
                    holder = int(self.path.read_text() or 0)
                except (OSError, ValueError):
                    holder = 0
                if holder and holder != os.getpid() and pid_alive(holder):
                    return holder
                self.path.unlink(missing_ok=True)  # stale: its process died
                continue
            with os.fdopen(fd, "w") as f:
                f.write(str(os.getpid()))
            return None
        return None

    def release(self) -> None:
        self.path.unlink(missing_ok=True)


def run_job(cfg: DictConfig, job_dir: Path, overrides: list[str] = ()) -> dict:
    point = to_point(cfg)  # range checks before any work; raises ValueError naming the key
    key = config_hash(cfg)
    watch_sweep()
    remove_stale_temporaries(job_dir)
    claim = Claim(job_dir)
    holder = claim.take()
    if holder is not None:
        log.info(f"{job_dir.name}: being computed by another process (pid {holder}), left to it")
        return {"status": "claimed", "holder": holder}
    try:
        row = reusable_row(job_dir, key, cfg.resume)
        if row is not None:
            return row
        compile_kernels()  # a cache load in a sweep's workers: the sweeper compiled before fanning out
        recording = Recording(point, job_dir) if point.extra["record"].rerun else None
        with ProgressBar(point, job_dir.name):
            result = run_point(point)
        result.row = {**swept_columns(cfg, list(overrides)), **result.row}
        if recording is not None:
            recording.finish(result)
        write_job(job_dir, result, key, cfg)
    finally:
        claim.release()
    row = result.row
    log.info(f"{job_dir.name}: {row['status']} {summary_line(row)} ({row['wall_s']:.2f} s) {row.get('message') or ''}")
    return row


@hydra.main(config_path="pkg://pipelines.conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    try:
        hydra_cfg = HydraConfig.get()
        job_dir = Path(hydra_cfg.runtime.output_dir)
        row = run_job(cfg, job_dir, list(hydra_cfg.overrides.task))
        if hydra_cfg.mode == RunMode.RUN:  # a sweep says where its table is when it merges
            log.info(f"output: {job_dir} (the row: {job_dir / RESULT}, traces: {job_dir / 'traces'})")
        return row
    except ValueError as exc:  # bad input: a clear message and a non-zero exit, no traceback
        log.error(str(exc))
        sys.exit(2)


def composition_error(argv: list[str]) -> str | None:
    """One line for input that Hydra itself cannot compose (an unknown key, a wrong type, a
    missing option), found on a sweep's first point before Hydra starts: Hydra would print a
    few lines and exit 1 where atpid's own checks print one and exit 2. None when it composes
    (or when the arguments ask Hydra for something else: --help, --cfg, completion)."""
    from hydra import compose, initialize_config_module
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    if any(a.startswith("-") and a not in ("-m", "--multirun") for a in argv):
        return None
    try:
        parsed = OverridesParser.create().parse_overrides([a for a in argv if not a.startswith("-")])
        first = []
        for o in parsed:
            if not o.is_sweep_override():
                first.append(o.input_line)
                continue
            prefix = "~" if o.is_delete() else "++" if o.is_force_add() else "+" if o.is_add() else ""
            first.append(f"{prefix}{o.key_or_group}={next(o.sweep_string_iterator())}")
    except HydraException:
        return None  # the grammar (or a glob over groups): Hydra says it itself
    try:
        with initialize_config_module("pipelines.conf", version_base="1.3"):
            compose("config", overrides=first)
    except (HydraException, OmegaConfBaseException) as exc:
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        keep = [line for line in lines if not line.startswith(("full_key:", "object_type=", "reference_type="))]
        return " ".join(keep).split(" Config search path:")[0] or type(exc).__name__
    return None


def cli() -> None:
    """``atpid-sweep`` and ``python -m pipelines.sweep``: Hydra's command line, with input it
    cannot compose reported in one line and exit code 2, as atpid's own checks do."""
    problem = composition_error(sys.argv[1:])
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        sys.exit(2)
    main()


if __name__ == "__main__":
    cli()
