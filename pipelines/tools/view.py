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

from pipelines.engine.exits import INCOMPLETE, BadArgument, guarded

START_S = 20.0  # how long the web viewer may take to answer


def viewer_binary() -> Path:
    """The viewer itself (the rerun-sdk wheel ships it in ``rerun_cli``)."""
    return Path(str(importlib.resources.files("rerun_cli") / "rerun"))


RECORDING_MAGIC = b"RRF"  # an .rrd file's first bytes (RRF2 and its predecessors)


def _port_free(bind: str, port: int) -> bool:
    """Whether a server could listen on the port now: ``SO_REUSEADDR`` as the viewer's own
    servers set it, so that the sockets of a connection that just closed (TIME_WAIT) do not
    count as busy."""
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def _bind_problem(bind: str) -> str | None:
    """Why this machine cannot serve on ``bind``, else None."""
    try:
        infos = socket.getaddrinfo(bind, 0, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        return f"not an address or a host name this machine resolves ({exc.strerror})"
    family, _, _, _, address = infos[0]
    with socket.socket(family) as s:
        try:
            s.bind((address[0], 0))
        except OSError as exc:
            return f"not an address of this machine ({exc.strerror})"
    return None


def _listener(port: int) -> tuple[int, str] | None:
    """The process listening on a TCP port of this machine (pid, command line), where /proc says."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 9 and fields[3] == "0A" and int(fields[1].rsplit(":", 1)[1], 16) == port:  # LISTEN
                inodes.add(f"socket:[{fields[9]}]")
    for proc in Path("/proc").iterdir() if inodes else ():
        if not proc.name.isdigit():
            continue
        try:
            if any(os.readlink(fd) in inodes for fd in (proc / "fd").iterdir()):
                command = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
                return int(proc.name), command
        except OSError:
            continue
    return None


def _busy(key: str, port: int, bind: str) -> str:
    """What to say of a port already in use: its holder, and how to stop it where it is a viewer."""
    holder = _listener(port)
    if holder is None:
        return f"{key}={port}: already in use on {bind} (pick another)"
    pid, command = holder
    if "rerun" in command:
        return (
            f"{key}={port}: held by a rerun viewer still running (pid {pid}: {command[:80]}); "
            f"stop it with kill {pid}, or pick another port"
        )
    return f"{key}={port}: already in use on {bind} by pid {pid} ({command[:80]}); pick another"


def _recording_problem(path: Path) -> str | None:
    """Why ``path`` is not a rerun recording to open, else None."""
    if path.is_dir():
        return "a folder, not a recording file"
    if not path.is_file():
        return "no such file"
    if path.suffix != ".rrd":
        return "not a rerun recording (.rrd)"
    try:
        with open(path, "rb") as f:
            head = f.read(len(RECORDING_MAGIC))
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if head != RECORDING_MAGIC:
        return "not a rerun recording (it does not start as an .rrd file does)"
    return None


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


@guarded
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recording", type=Path, help="a .rrd file (a point's recording, or a sweep's sweep.rrd)")
    parser.add_argument("--web", action="store_true", help="serve the web viewer headless and print its address")
    parser.add_argument("--bind", default="127.0.0.1", help="address to serve on with --web (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=9876, help="gRPC port of the recording with --web (9876)")
    parser.add_argument("--web-port", type=int, default=9090, help="HTTP port of the web viewer with --web (9090)")
    args = parser.parse_args(argv)
    path = args.recording
    problem = _recording_problem(path)
    if problem is not None:
        raise BadArgument(f"recording={str(path)!r}: {problem}")
    env = {**os.environ, "RERUN_ANALYTICS": "false"}
    if args.web:
        for key, port in (("--port", args.port), ("--web-port", args.web_port)):
            if not 0 < port < 65536:
                raise BadArgument(f"{key}={port}: not a port number")
        if args.port == args.web_port:
            raise BadArgument(
                f"--port={args.port} and --web-port={args.web_port}: the viewer needs two different ports"
            )
        problem = _bind_problem(args.bind)
        if problem is not None:
            raise BadArgument(f"--bind={args.bind}: {problem}")
        for key, port in (("--port", args.port), ("--web-port", args.web_port)):
            if not _port_free(args.bind, port):
                raise BadArgument(_busy(key, port, args.bind))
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
            raise BadArgument("no display to open the native viewer on: use --web (and open the address it prints)")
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
                    return INCOMPLETE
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
