"""A sweep's progress: one bar on a terminal, a line every few seconds elsewhere."""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

# --- progress ------------------------------------------------------------------------------


def _columns(stream) -> int:
    """The terminal's width, 0 where it cannot be known."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (OSError, ValueError, AttributeError):
        return 0


class Progress:
    """One bar for the whole sweep on a terminal (k/N, rate, ETA); elsewhere, and on a terminal
    of unknown size, a line every ``every`` seconds with the same, so that a long point is never
    silent for longer. Interrupted, the bar goes: the line after it says how many rows were kept."""

    def __init__(self, total: int, label: str = "points", every: float = 5.0, stream=None):
        self.total, self.label, self.every = total, label, every
        self.stream = stream or sys.stderr
        self.done = 0
        self.detail = ""
        self.status = ""  # what the launcher says of its tasks (a cluster's: pending, running, failed)
        self.start = time.perf_counter()
        self.lock = threading.Lock()
        self.bar = None
        self.stop = threading.Event()
        self.following = threading.Event()
        self.thread = None
        self.listeners: list[Callable[[list[dict]], None]] = []  # told of every point done (the live view)

    def __enter__(self) -> Progress:
        if self.total == 0:
            return self
        if self.stream.isatty() and _columns(self.stream) > 0:  # a terminal of unknown size gets the lines
            self.bar = tqdm(total=self.total, unit="pt", desc="sweep", file=self.stream, dynamic_ncols=True)
            self.redirect = logging_redirect_tqdm()  # a log line goes above the bar, not through it
            self.redirect.__enter__()
        else:
            self.thread = threading.Thread(target=self._heartbeat, name="heartbeat", daemon=True)
            self.thread.start()
        return self

    def __exit__(self, kind, *exc) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join(timeout=1)
        if self.bar is not None:
            self.redirect.__exit__(None, None, None)
            if kind is not None and not issubclass(kind, Exception):  # Ctrl-C: the count kept is said below
                self.bar.leave = False
            self.bar.close()

    def advance(self, n: int = 1) -> None:
        with self.lock:
            self.done += n
            self.detail = ""
            if self.bar is not None:
                self.bar.update(n)

    def landed(self, points: list[dict]) -> None:
        """Points done (``landing``s): counted, and passed on to the listeners."""
        self.advance(len(points))
        for listener in self.listeners:
            listener(points)

    def set_status(self, status: str) -> None:
        """What the launcher says of its tasks, on the bar and in every progress line."""
        with self.lock:
            self.status = status
            if self.bar is not None:
                self.bar.set_postfix_str(status, refresh=True)

    def tick(self, t: float, segment, commands) -> None:
        """A closed loop in this process says how far it is (simulated time)."""
        self.detail = f"the current point at {t:.0f} s simulated"

    def follow(self, tally: Path, every: float = 0.25) -> None:
        """Take in what the workers tally in ``tally`` (a JSON line per point), until told to stop."""
        self.following.clear()
        read: dict[Path, int] = {}  # bytes of whole lines taken in, per worker's file
        while True:
            stopping = self.following.wait(every)
            for path in sorted(p for p in tally.glob("*") if p.is_file()):
                with open(path, "rb") as f:
                    f.seek(read.get(path, 0))
                    text = f.read()
                whole = text[: text.rfind(b"\n") + 1]  # a line being written is taken next time
                if whole:
                    read[path] = read.get(path, 0) + len(whole)
                    self.landed([json.loads(line) for line in whole.splitlines()])
            if stopping:
                return

    def stop_following(self) -> None:
        self.following.set()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.nan
        eta = f"ETA {_clock(left)}" if math.isfinite(left) else "ETA unknown"
        detail = "".join(f"; {d}" for d in (self.status, self.detail) if d)
        return f"{self.done:,}/{self.total:,} {self.label}, {rate:.1f}/s, {_clock(elapsed)} elapsed, {eta}{detail}"

    def _heartbeat(self) -> None:
        while not self.stop.wait(self.every):
            print(self.line(), file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"
