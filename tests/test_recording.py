import importlib.resources
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc

import atpid
from atpid.control.closed_loop import run_closed_loop
from atpid.control.controllers import ControlSettings, MeasuredResponseController
from atpid.recording import LiveRecorder, RecordSettings, record
from tests.conftest import ctrl_c_reaches_it

RERUN = str(Path(sys.executable).parent / "rerun")  # installed with rerun-sdk, beside the interpreter
# The viewer binary itself: the `rerun` script above is a Python wrapper that starts it as a
# child, so stopping the wrapper would leave the viewer running.
VIEWER = str(importlib.resources.files("rerun_cli") / "rerun")


def read_columns(path):
    """{entity: {column: values}} of the temporal chunks of a recording, rows in time order."""
    out = {}
    for chunk in rrc.RrdReader(path).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        cols = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            if name.startswith("rerun."):
                continue
            cols.setdefault(name, []).extend(batch.column(name).to_pylist())
    for cols in out.values():
        order = np.argsort(cols["sim_time"], kind="stable")
        for k in cols:
            cols[k] = [cols[k][i] for i in order]
    return out


@pytest.fixture(scope="module")
def run():
    return atpid.simulate(atpid.Plant(), 0.02, 0.3922, 1.0)


def test_recording_holds_the_trajectory(tmp_path, run):
    path = record(run, tmp_path / "run.rrd", settings=RecordSettings(rerun=True, rate=200.0))
    columns = read_columns(path)
    for entity in (
        "/plot/beam",
        "/plot/ceiling",
        "/plot/grain",
        "/plot/height",
        "/plot/base",
        "/world/grain",
        "/world/container/floor",
        "/world/container/ceiling",
        "/world/beam",
        "/plot/impacts",
        "/events/impacts",
    ):
        assert entity in columns, entity
        assert "sim_time" in columns[entity]
    sampled = run.resample(200.0)
    beam = columns["/plot/beam"]
    assert len(beam["sim_time"]) == len(sampled.t) == 201
    times = np.array([t.total_seconds() if hasattr(t, "total_seconds") else t * 1e-9 for t in beam["sim_time"]])
    np.testing.assert_allclose(times, sampled.t, atol=1e-9)
    np.testing.assert_allclose(np.ravel(beam["Scalars:scalars"]), sampled.x_s)
    np.testing.assert_allclose(np.ravel(columns["/plot/ceiling"]["Scalars:scalars"]), sampled.x_s + 0.3922)
    grain = np.array(columns["/plot/grain"]["Scalars:scalars"])
    np.testing.assert_allclose(grain[:, 0], sampled.x_g)
    np.testing.assert_allclose(grain[:, 1] - grain[:, 0], 2 * run.plant.grain_radius)
    centres = np.array(columns["/world/grain"]["Ellipsoids3D:centers"])[:, 0]  # one sphere a row (float32)
    np.testing.assert_allclose(centres[:, 2], sampled.x_g + run.plant.grain_radius, atol=1e-6)
    assert "/plot/floor" not in columns  # the floor is the beam tip: one series, not two
    texts = [row[0] for row in columns["/events/impacts"]["TextLog:text"]]
    assert len(texts) == len(run.impacts)
    assert any(text.startswith("floor impact") for text in texts)


def test_blueprint_is_shipped_and_the_file_verifies(tmp_path, run):
    path = record(run, tmp_path / "run.rrd")
    assert rrc.RrdReader(path).blueprints()
    proc = subprocess.run(
        [RERUN, "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        env={**os.environ, "RERUN_ANALYTICS": "false"},
    )
    assert proc.returncode == 0, proc.stderr
    assert "verified without error" in proc.stdout + proc.stderr


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _closed_loop_live(tmp_path, settings):
    plant = atpid.Plant(grain_mass=0.2)
    control = ControlSettings(duration=2.0)
    recorder = LiveRecorder(plant, tmp_path / "live.rrd", settings)
    ticks = []

    def on_tick(t, segment, commands):
        ticks.append(t)
        recorder.on_tick(t, segment, commands)

    result = run_closed_loop(
        plant, MeasuredResponseController(control), amplitude=0.01, control=control, on_tick=on_tick
    )
    path = recorder.close(result.trajectory, result.commands)
    return recorder, result, path, ticks


def test_live_mode_without_a_viewer_falls_back_to_the_file(tmp_path, caplog):
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"  # nobody listens there
    recorder, result, path, ticks = _closed_loop_live(
        tmp_path, RecordSettings(rerun=True, mode="live", connect_url=url)
    )
    assert recorder.where == "file"
    assert "no rerun viewer" in caplog.text
    columns = read_columns(path)
    # nothing streamed (no viewer), nothing lost: the file, written whole at the end, covers the run
    assert recorder.rec is None and len(ticks) > 4
    times = np.array([t.total_seconds() for t in columns["/plot/beam"]["sim_time"]])
    assert times.min() <= 1 / 200.0 and times.max() >= result.trajectory.t_end - 1 / 200.0
    assert np.all(np.diff(times) <= 1 / 200.0 + 1e-9)  # no gap
    assert len(columns["/events/commands"]["TextLog:text"]) == len(result.commands)
    assert set(columns["/events/commands"]["TextLog:level"][0]) <= {"INFO"}  # commands are news, not warnings


def test_live_file_is_about_as_large_as_a_file_mode_one(tmp_path):
    """Batched sends: the live recording of a closed loop stays within twice the size of the same
    run recorded at the end (a chunk per tick made it 40 times larger)."""
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    _, result, live, _ = _closed_loop_live(tmp_path, RecordSettings(rerun=True, mode="live", connect_url=url))
    whole = record(result.trajectory, tmp_path / "file.rrd", commands=result.commands)
    assert live.stat().st_size <= 2 * whole.stat().st_size


def test_a_headless_machine_serves_a_recording_to_the_web_viewer(tmp_path, run):
    """The README's way to look at a recording without a display: the viewer binary serves the
    web viewer over HTTP and the recording over gRPC; both answer."""
    path = record(run, tmp_path / "run.rrd")
    web, grpc = _free_port(), _free_port()
    server = subprocess.Popen(
        [VIEWER, "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc), "--bind", "127.0.0.1", str(path)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_ANALYTICS": "false"},
        start_new_session=True,
    )
    try:
        page = None
        deadline = time.time() + 20
        while page is None and time.time() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=1) as response:
                    page = (response.status, response.read(2000).decode(errors="replace"))
            except OSError:
                time.sleep(0.2)
        assert page is not None and page[0] == 200 and "web viewer" in page[1].lower()
        socket.create_connection(("127.0.0.1", grpc), timeout=2).close()  # the recording's gRPC server
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=10)


def test_live_mode_streams_to_a_running_viewer(tmp_path):
    port = _free_port()
    server = subprocess.Popen(
        [VIEWER, "--serve-grpc", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_ANALYTICS": "false"},
        start_new_session=True,  # its own process group, stopped whole below
    )
    try:
        deadline = time.time() + 20
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        recorder, result, path, _ = _closed_loop_live(
            tmp_path, RecordSettings(rerun=True, mode="live", connect_url=url)
        )
        assert recorder.where == "live+file"
        assert "/plot/beam" in read_columns(path)  # the file is kept as well
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=10)


def test_atpid_view_serves_the_web_viewer_and_stops_all_of_it_on_ctrl_c(tmp_path, run):
    """atpid-view --web prints the address, the page answers, and one Ctrl-C stops the viewer
    it started (its own child, in a process group of its own): both ports are free again."""
    import psutil

    path = record(run, tmp_path / "run.rrd")
    web, grpc = _free_port(), _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipelines.tools.view", str(path), "--web", "--port", str(grpc), "--web-port", str(web)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ctrl_c_reaches_it,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"web viewer: http://127.0.0.1:{web}/?url=rerun%2Bhttp"), line
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=5) as response:
            assert response.status == 200
        children = psutil.Process(proc.pid).children(recursive=True)
        assert children  # the viewer
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert "stopped" in proc.stderr.read()
        gone, alive = psutil.wait_procs(children, timeout=10)
        assert not alive
        for port in (web, grpc):
            with socket.socket() as s:
                s.bind(("127.0.0.1", port))  # free again
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize(
    "args, message",
    [
        (["missing.rrd"], "no such file"),
        (["run.txt"], "not a rerun recording"),
        (["run.rrd", "--web", "--port", "0"], "--port=0"),
    ],
)
def test_atpid_view_refuses_bad_input_in_one_line(tmp_path, args, message):
    (tmp_path / "run.txt").write_text("x")
    (tmp_path / "run.rrd").write_bytes(b"RRF2" + bytes(12))
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.tools.view", *args], cwd=tmp_path, capture_output=True, text=True
    )
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr


def _refusal(capsys, args) -> str:
    from pipelines.tools import view

    with pytest.raises(SystemExit) as stop:
        view.main(args)
    assert stop.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    "args, message",
    [
        (["notes.rrd"], "not a rerun recording (it does not start as an .rrd file does)"),  # text renamed .rrd
        (["folder.rrd"], "a folder, not a recording file"),
        (["run.rrd", "--web", "--port", "9876", "--web-port", "9876"], "the viewer needs two different ports"),
        (["run.rrd", "--web", "--bind", "203.0.113.7"], "--bind=203.0.113.7: not an address of this machine"),
        (["run.rrd", "--web", "--bind", "no-such-host.invalid"], "not an address or a host name"),
    ],
)
def test_atpid_view_says_what_is_wrong(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.rrd").write_text("some notes, not a recording")
    (tmp_path / "folder.rrd").mkdir()
    (tmp_path / "run.rrd").write_bytes(b"RRF2" + bytes(12))
    assert message in _refusal(capsys, args)


def test_atpid_view_names_a_stale_viewer_on_its_port(tmp_path, monkeypatch, capsys):
    """A viewer left running (a kill -9 of atpid-view leaves it holding its ports): the refusal
    names its pid and how to stop it."""
    port = _free_port()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import socket, time; s = socket.socket(); s.bind(('127.0.0.1', {port})); "
            "s.listen(); print('up', flush=True); time.sleep(60)",
            "rerun",
            "--serve-web",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "up"
        monkeypatch.chdir(tmp_path)
        (tmp_path / "run.rrd").write_bytes(b"RRF2" + bytes(12))
        err = _refusal(capsys, ["run.rrd", "--web", "--port", str(port), "--web-port", str(_free_port())])
        assert f"held by a rerun viewer still running (pid {holder.pid}" in err and f"kill {holder.pid}" in err
    finally:
        holder.kill()
        holder.wait()


def test_a_port_whose_last_connection_just_closed_is_free(tmp_path):
    """Sockets in TIME_WAIT (a browser tab that was connected) do not make the viewer's own
    ports look busy: it restarts on them at once."""
    from pipelines.tools.view import _port_free

    with socket.socket() as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", 0))
        port = server.getsockname()[1]
        server.listen()
        client = socket.create_connection(("127.0.0.1", port))
        conn, _ = server.accept()
        conn.close()  # the server side closes first: its end of the connection waits in TIME_WAIT
        client.close()
    with socket.socket() as plain:  # a probe without SO_REUSEADDR calls it busy
        with pytest.raises(OSError):
            plain.bind(("127.0.0.1", port))
    assert _port_free("127.0.0.1", port)


def test_the_3d_view_opens_framed_on_the_container():
    """The container, not the beam's arrow, sets the 3-D view: the eye follows the floor, looks
    at the container from a few tens of centimetres, and no empty grid is drawn."""
    from atpid.recording import BEAM_DRAWN, CONTAINER_HALF_WIDTH, blueprint

    view = blueprint().root_container.contents[1]
    eye = view.properties["EyeControls3D"]
    assert eye.tracking_entity.as_arrow_array().to_pylist() == ["world/container/floor"]
    position = np.array(eye.position.as_arrow_array().to_pylist()[0])
    target = np.array(eye.look_target.as_arrow_array().to_pylist()[0])
    assert 5 * CONTAINER_HALF_WIDTH < np.linalg.norm(position - target) < 1.0
    assert view.properties["LineGrid3D"].visible.as_arrow_array().to_pylist() == [False]
    assert BEAM_DRAWN < 0.5  # the beam is a schematic, not the scale of the view
