"""Open a rerun recording: the native viewer, or the web viewer served from this machine.

    atpid-view data/sweeps/NAME/recordings/JOB_KEY.rrd          # the native viewer (a display)
    atpid-view data/sweeps/NAME/sweep.rrd --web                 # headless: prints the address

With ``--web`` the viewer serves the web viewer over HTTP (``--web-port``, 9090) and the
recording over gRPC (``--port``, 9876), both on ``--bind`` (127.0.0.1: forward the two ports
over ssh to look from your own machine), and prints the address to open. Ctrl-C stops
everything it started: the viewer is started in a process group of its own and stopped whole
(the ``rerun`` script is a Python wrapper; stopping it alone left the viewer holding its ports).
"""

from __future__ import annotations

import argparse
import importlib.resources
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

START_S = 20.0  # how long the web viewer may take to answer


def viewer_binary() -> Path:
    """The viewer itself (the rerun-sdk wheel ships it in ``rerun_cli``)."""
    return Path(str(importlib.resources.files("rerun_cli") / "rerun"))


def _port_free(bind: str, port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def _answers(bind: str, port: int) -> bool:
    try:
        socket.create_connection((bind, port), timeout=0.3).close()
    except OSError:
        return False
    return True


def _stop(proc: subprocess.Popen) -> None:
    """Stop the viewer's whole process group: SIGTERM, then SIGKILL after 5 s."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recording", type=Path, help="a .rrd file (a point's recording, or a sweep's sweep.rrd)")
    parser.add_argument("--web", action="store_true", help="serve the web viewer headless and print its address")
    parser.add_argument("--bind", default="127.0.0.1", help="address to serve on with --web (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=9876, help="gRPC port of the recording with --web (9876)")
    parser.add_argument("--web-port", type=int, default=9090, help="HTTP port of the web viewer with --web (9090)")
    args = parser.parse_args(argv)
    path = args.recording
    if not path.is_file():
        parser.error(f"recording={str(path)!r}: no such file")
    if path.suffix != ".rrd":
        parser.error(f"recording={str(path)!r}: not a rerun recording (.rrd)")
    env = {**os.environ, "RERUN_ANALYTICS": "false"}
    if args.web:
        for key, port in (("--port", args.port), ("--web-port", args.web_port)):
            if not 0 < port < 65536:
                parser.error(f"{key}={port}: not a port number")
            if not _port_free(args.bind, port):
                parser.error(f"{key}={port}: already in use on {args.bind} (a viewer still running? pick another)")
        command = [
            str(viewer_binary()),
            "--serve-web",
            "--web-viewer-port",
            str(args.web_port),
            "--port",
            str(args.port),
            "--bind",
            args.bind,
            str(path),
        ]
    else:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or sys.platform == "darwin"):
            parser.error("no display to open the native viewer on: use --web (and open the address it prints)")
        command = [str(viewer_binary()), str(path)]
    proc = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True
    )
    # SIGTERM (a job scheduler, a kill) stops the viewer as Ctrl-C does
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        if args.web:
            deadline = time.monotonic() + START_S
            while not _answers(args.bind, args.web_port):
                if proc.poll() is not None or time.monotonic() > deadline:
                    print(f"error: the web viewer did not start (exit {proc.poll()})", file=sys.stderr)
                    return 1
                time.sleep(0.1)
            grpc = f"rerun+http://{args.bind}:{args.port}/proxy"
            print(f"web viewer: http://{args.bind}:{args.web_port}/?url={quote(grpc, safe='')}", flush=True)
            print("Ctrl-C stops it.", flush=True)
        return proc.wait()
    except KeyboardInterrupt:
        print("stopped: the viewer and everything it started", file=sys.stderr)
        return 0
    finally:
        _stop(proc)


if __name__ == "__main__":
    sys.exit(main())
