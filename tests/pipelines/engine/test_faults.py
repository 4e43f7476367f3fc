"""Nothing lost, whatever fails: corrupt files, failing recordings and writers, a full disk,
killed workers, a terminated or interrupted sweep, two sweeps into one name. Each case checks
the table afterwards."""

import errno
import os
import subprocess
import sys
import time

import pandas as pd
import pandas.testing as pdt
import psutil
import pytest

from pipelines.engine import store
from pipelines.engine.store import CORRUPT, ROWS, TRACES, Claim
from pipelines.tools import collect
from pipelines.tools.collect import INCOMPLETE
from tests.pipelines.conftest import SMALL, comparable, run_sweep, small

# the fault tier: make test runs it after the rest (pytest -m faults)
pytestmark = pytest.mark.faults

POINTS = ["amplitude=0.01,0.02,0.03"]
EACH_ITS_OWN_BATCH = ["hydra.launcher.points_per_chunk=1", "hydra.launcher.fan_out=always"]
IN_THIS_PROCESS = ["hydra.launcher.points_per_chunk=1", "hydra.launcher.n_jobs=1"]  # a batch per point


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The table of an undisturbed sweep, to compare the others with."""
    out = tmp_path_factory.mktemp("ref")
    proc = run_sweep(*POINTS, *SMALL, "name=ref", "-m", cwd=out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return pd.read_parquet(out / "data" / "sweeps" / "ref" / "results.parquet")


def sweep_into(here, *extra):
    return here(*POINTS, *SMALL, *IN_THIS_PROCESS, "name=sweep", *extra)


def batches(here):
    return sorted((here.dir("sweep") / ROWS).glob("*.parquet"))


def collect_exit(folder) -> int:
    with pytest.raises(SystemExit) as info:
        collect.main([str(folder)])
    return info.value.code


@pytest.mark.parametrize("victim", ["rows", "traces/tuning_candidates", "traces/time_series"])
def test_a_corrupt_batch_is_named_moved_aside_and_recomputed(here, caplog, reference, victim):
    assert sweep_into(here) == 0
    out = here.dir("sweep")
    tag = batches(here)[1].name
    bad = out / victim / tag
    bad.write_bytes(b"garbage, not Parquet")
    # collect names the file, moves its batch aside, and says the table is incomplete
    assert collect_exit(out) == INCOMPLETE
    assert str(bad) in caplog.text and (out / CORRUPT / victim / tag).exists()
    assert len(pd.read_parquet(out / "results.parquet")) == 2
    # the next run of the sweep recomputes that point: the table is whole again
    assert sweep_into(here) == 0 and "2 done already" in here.log
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def test_a_truncated_trace_is_detected_on_resume(here, reference):
    assert sweep_into(here) == 0
    trace = next((here.dir("sweep") / TRACES / "time_series").glob("*.parquet"))
    trace.write_bytes(trace.read_bytes()[: trace.stat().st_size // 2])
    assert sweep_into(here) == 0
    assert "corrupt batch moved to corrupt/" in here.log and "2 done already" in here.log
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def test_a_recording_that_cannot_be_written_keeps_the_result_and_is_not_done(here):
    """The result is kept beside recording_error; the point is not done, so the sweep exits 3
    and the next run, once the file can be written, writes it."""
    args = ["amplitude=0.01,0.02", "control_mode=measured", "grain_mass=0.2", "record=rerun", *SMALL, "name=rec"]
    assert here(*args) == 0
    table = here.table("rec").set_index("amplitude")
    path = here.dir("rec") / "recordings" / f"amplitude=0.01_{table.point[0.01][:8]}.rrd"
    path.unlink()
    path.mkdir()  # a folder where the file goes
    assert here(*args, "resume=never") == INCOMPLETE and "recording" in here.log
    table = here.table("rec").set_index("amplitude")
    assert (table.status == "ok").all() and (table.reduction_pct > 50).all()  # both results kept
    assert "recording file" in table.recording_error[0.01] and pd.isna(table.recording_error[0.02])
    assert pd.isna(table.recording[0.01]) and table.recording[0.02].endswith(".rrd")
    path.rmdir()
    assert here(*args) == 0 and "1 done already" in here.log
    assert path.stat().st_size > 10_000 and here.table("rec").recording.notna().all()


def test_a_full_disk_while_recording_ends_the_point_with_its_cause_and_the_sweep_with_exit_3(here, monkeypatch):
    """ENOSPC while a recording is written (rerun's own file sink waited forever on it): the
    point keeps its result with recording_error, no partial file is left, the sweep exits 3."""
    import errno

    import atpid.files

    real_open = open

    def full(path, mode="r", *a, **k):
        if "w" in mode and str(path).endswith(".tmp"):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real_open(path, mode, *a, **k)

    monkeypatch.setattr(atpid.files, "open", full, raising=False)
    args = ["amplitude=0.01,0.02", "control_mode=measured", "grain_mass=0.2", "record=rerun", *SMALL, "name=full"]
    assert here(*args, *IN_THIS_PROCESS) == INCOMPLETE
    table = here.table("full")
    assert (table.status == "ok").all() and table.recording_error.str.contains("No space left").all()
    assert not list(here.dir("full").glob("recordings/*"))  # no part of a file


def test_a_live_viewer_that_drops_out_costs_only_the_stream(tmp_path, monkeypatch):
    """A viewer that fails mid-run: streaming stops, the run goes on, the file is written whole."""
    import atpid
    from atpid.control.controllers import ControlSettings
    from atpid.operating_point import OperatingPoint, RecordSettings, run_point
    from pipelines.engine.worker import Recording

    record = RecordSettings(rerun=True, mode="live", connect_url="rerun+http://127.0.0.1:9/proxy")
    point = OperatingPoint(
        amplitude=0.01,
        grain_mass=0.2,
        control_mode="measured",
        control=ControlSettings(duration=3.0),
        sensor=atpid.SensorSettings(),
        record=record,
    )
    recording = Recording(point, point.build_plant(), tmp_path / "recording.rrd")
    ticks = []

    def dropped(t, segment, commands):
        ticks.append(t)
        if len(ticks) > 5:
            raise ConnectionError("viewer went away")

    monkeypatch.setattr(recording.live, "on_tick", dropped)
    result = run_point(point, on_tick=recording.on_tick)
    recording.finish(result)
    assert result.status == "ok" and result.row["reduction_pct"] > 50
    assert "viewer went away" in result.row["recording_error"]
    assert (tmp_path / "recording.rrd").stat().st_size > 10_000  # written whole at the end


def full_disk_for(kind, monkeypatch):
    written = store.write_table

    def write(frame, path, *args, **kw):
        if kind in path.parts:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return written(frame, path, *args, **kw)

    monkeypatch.setattr(store, "write_table", write)


def test_a_full_disk_for_a_trace_keeps_the_rows_and_the_next_run_writes_it(here, monkeypatch, reference):
    with monkeypatch.context() as full:
        full_disk_for("time_series", full)
        assert sweep_into(here) == INCOMPLETE and "traces could not be written" in here.log
    table = here.table("sweep")
    assert (table.status == "ok").all() and table.trace_error.str.contains("time_series").all()
    assert sweep_into(here) == 0 and "0 done already" in here.log  # rows without their traces are not done
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def test_a_full_disk_for_the_rows_is_one_line_and_exit_3(here, monkeypatch, capsys):
    full_disk_for(ROWS, monkeypatch)
    assert sweep_into(here) == INCOMPLETE
    err = capsys.readouterr().err
    assert "no space left on the device" in err and "Traceback" not in err


def test_a_merge_with_nothing_to_merge_says_so(tmp_path, caplog):
    assert collect_exit(tmp_path) == INCOMPLETE and "nothing to merge" in caplog.text


def children_of(pid):
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def start_sweep(folder, *extra, points=POINTS):
    return subprocess.Popen(
        [sys.executable, "-m", "pipelines.sweep", *points, *small(*extra), *EACH_ITS_OWN_BATCH, "name=sweep", "-m"],
        cwd=folder,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def wait_for(condition, timeout=120):
    deadline = time.time() + timeout
    while not condition() and time.time() < deadline:
        time.sleep(0.05)
    return condition()


def command_line(process) -> str:
    """A process's command line; empty for one that ended meanwhile (a killed worker's pid can
    vanish between the listing and the read: /proc/PID/cmdline is gone)."""
    try:
        return " ".join(process.cmdline())
    except (psutil.NoSuchProcess, psutil.ZombieProcess, FileNotFoundError, ProcessLookupError):
        return ""


def busy_workers(pid):
    return [p for p in children_of(pid) if "loky" in command_line(p) and "resource_tracker" not in command_line(p)]


SIX = ["amplitude=0.01,0.015,0.02,0.025,0.03,0.035"]


def killed_sweep(folder, kills: int):
    """A sweep whose loky workers all get SIGKILLed (the OOM killer) ``kills`` times, once per
    attempt, while at work on their chunks (this process computes points while they start)."""
    proc = start_sweep(folder, "control.duration=300", points=SIX)  # points of seconds, to kill them mid-way
    for _ in range(kills):
        assert wait_for(lambda: len(busy_workers(proc.pid)) == 2)
        time.sleep(2.0)  # started, and at work
        for worker in busy_workers(proc.pid):
            worker.kill()
        time.sleep(0.5)
    output, _ = proc.communicate(timeout=300)
    return proc, output


@pytest.mark.slow  # its retry is also the first half of the next test's
def test_a_worker_killed_once_costs_a_rerun_not_the_sweep(tmp_path):
    """loky stops every chunk in flight when a worker dies; the sweep runs the points without a
    row once more and the table is whole."""
    proc, output = killed_sweep(tmp_path, kills=1)
    assert proc.returncode == 0, output[-3000:]
    assert "the sweep did not finish" in output and "once more" in output and "Traceback" not in output
    table = pd.read_parquet(tmp_path / "data" / "sweeps" / "sweep" / "results.parquet")
    assert len(table) == 6 and (table.status == "ok").all()


def test_a_worker_killed_every_time_leaves_failed_rows_naming_the_cause(tmp_path):
    """Killed again on the second attempt: every row already computed is kept, the lost points
    are failed rows naming the cause, the exit code says the table is incomplete, and the next
    run of the sweep computes them."""
    proc, output = killed_sweep(tmp_path, kills=2)
    assert proc.returncode == INCOMPLETE, output[-3000:]
    out = tmp_path / "data" / "sweeps" / "sweep"
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 6
    lost = table[table.status == "failed"]
    assert len(lost) >= 1 and lost.message.str.contains("TerminatedWorkerError").all()
    assert (table.status == "ok").sum() >= 2 and not lost.stale.any()  # the rows computed are kept
    again = run_sweep(*SIX, *small("control.duration=300"), "name=sweep", "-m", timeout=600, cwd=tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    assert (pd.read_parquet(out / "results.parquet").status == "ok").all()


def test_two_sweeps_into_one_name_compute_each_point_once(tmp_path, reference):
    first, second = start_sweep(tmp_path), start_sweep(tmp_path)
    logs = [p.communicate(timeout=300)[0] for p in (first, second)]
    out = tmp_path / "data" / "sweeps" / "sweep"
    rows = pd.concat([pd.read_parquet(p) for p in out.glob(f"{ROWS}/*.parquet")])
    assert len(rows) == 3 and rows.point.is_unique, logs  # each point once, by one of the two
    assert {first.returncode, second.returncode} <= {0, store_held()}, logs
    assert (
        subprocess.run([sys.executable, "-m", "pipelines.tools.collect", str(out)], capture_output=True).returncode == 0
    )
    pdt.assert_frame_equal(comparable(pd.read_parquet(out / "results.parquet")), comparable(reference))


def store_held():
    from pipelines.engine.exits import HELD

    return HELD


def newer_copy(root, batch, tag, first=None):
    """Another sweep's batch that replaces the rows of ``batch`` (its ``first`` rows, or all)
    with later ``finished``, its rows file written as a worker writes one, without traces."""
    rows = store.read_table(batch).iloc[:first]
    rows["finished"] += pd.Timedelta(seconds=1)
    store.write_table(rows, root / ROWS / store.part_name(tag), {"traces": "[]"})


def compacted_away(root, batch):
    """What another sweep's merge does to a batch all of whose rows were replaced."""
    for path in [batch, *(root / TRACES).glob(f"*/{batch.name}")]:
        path.unlink()


def test_a_batch_compacted_by_another_merge_while_it_is_read_is_neither_corrupt_nor_lost(here, monkeypatch):
    """The listing is taken, then another sweep writes a batch replacing one listed and its merge
    removes the replaced one before this read reaches it: the view is read again, and holds the
    point, from the newer batch; nothing is named corrupt or moved aside."""
    assert sweep_into(here) == 0
    root, first = here.dir("sweep"), batches(here)[0]
    key = store.read_table(first).point.iloc[0]
    read, raced = store.read_with_metadata, []

    def racing(path):
        if path == first and not raced:
            raced.append(path)
            newer_copy(root, first, "1x99999-other")
            compacted_away(root, first)
        return read(path)

    monkeypatch.setattr(store, "read_with_metadata", racing)
    stored = store.load(root)
    assert raced == [first]  # the race happened
    assert stored.corrupt == [] and not (root / CORRUPT).exists()
    assert len(stored.rows) == 3 and stored.rows.loc[key, "tag"] == "1x99999-other"


def test_a_merge_whose_batch_another_merge_compacted_first_goes_on(here):
    """This merge sees a batch one of whose rows a newer batch replaced, to be rewritten; by the
    time it gets there, another sweep replaced the rest and its merge removed the batch. This
    one goes on: not an error, not a corrupt file, and it keeps the newest rows."""
    assert here(*POINTS, *SMALL, "hydra.launcher.n_jobs=1", "name=sweep") == 0  # one batch of three
    root, (batch,) = here.dir("sweep"), batches(here)
    newer_copy(root, batch, "1x00001-other", first=1)
    stale = store.load(root)  # this merge's view: the batch is to be rewritten without its first row
    newer_copy(root, batch, "1x00002-other")
    store.merge(root)  # the other sweep's merge: the batch replaced whole, removed
    merged = store.merge(root, loaded=stale)
    assert merged.corrupt == [] and not (root / CORRUPT).exists()
    assert len(merged.rows) == 3 and (merged.rows.status == "ok").all()
    assert [p.name for p in batches(here)] == [store.part_name("1x00002-other")]


@pytest.mark.parametrize("resume, again", [("same_code", False), ("never", True)])
def test_a_point_whose_row_another_sweep_wrote_since_the_plan_is_not_computed_again(here, monkeypatch, resume, again):
    """A sweep that planned its points before another sweep into the same name wrote their rows
    (and released their claims) finds each row once it has claimed the point, and keeps it: the
    batches are the other's. ``resume=never`` computes them anyway, as it says."""
    from pipelines.engine import run

    assert sweep_into(here) == 0
    before = batches(here)
    planned = store.load(here.dir("nothing"))  # the view before the other sweep wrote

    with monkeypatch.context() as racing:
        racing.setattr(run, "load", lambda root: planned)
        assert sweep_into(here, f"resume={resume}") == 0
    assert "0 done already" in here.log
    assert (batches(here) != before) is again
    assert len(here.table("sweep")) == 3 and (here.table("sweep").status == "ok").all()


def test_a_claim_names_its_process_by_pid_and_start_time(tmp_path):
    """A claim whose pid now belongs to another process (reused after a reboot or a long run)
    is stale and taken over; one whose process is this same live one is held."""
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        claim = Claim(tmp_path, "k")
        claim.path.parent.mkdir(parents=True)
        claim.path.write_text(f"{holder.pid} {store._start_time(holder.pid)} {os.uname().nodename}")
        assert Claim(tmp_path, "k").take() == holder.pid  # held by a live process
        claim.path.write_text(f"{holder.pid} 1 {os.uname().nodename}")  # the same pid, another start
        assert Claim(tmp_path, "k").take() is None  # stale: taken over
        claim.path.write_text(f"{holder.pid} 1 another-machine")
        assert Claim(tmp_path, "k").take() == holder.pid  # another machine's, freshly refreshed: held
        old = time.time() - store.CLAIM_STALE_S - 1
        os.utime(claim.path, (old, old))
        assert Claim(tmp_path, "k").take() is None  # not refreshed for long: its node is gone
    finally:
        holder.kill()
        holder.wait()


def test_stale_temporary_files_are_removed(here):
    assert sweep_into(here) == 0
    stale = here.dir("sweep") / ROWS / ".part-1.parquet.999999999.tmp"  # its writer is long gone
    stale.write_bytes(b"x" * 1000)
    assert sweep_into(here) == 0
    assert not stale.exists()


def test_report_names_an_unreadable_table(tmp_path, capsys):
    from pipelines import report

    (tmp_path / "results.parquet").write_bytes(b"not parquet")
    with pytest.raises(SystemExit) as info:
        report.main([str(tmp_path), "--out", str(tmp_path / "r")])
    message = capsys.readouterr().err
    assert info.value.code == 3 and message.count("\n") == 1 and str(tmp_path / "results.parquet") in message


# --- more faults: lost and garbage files, the live view, the progress channel, the report ----


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_garbage_merged_table_is_rebuilt_from_the_batches(here, reference):
    assert sweep_into(here) == 0
    (here.dir("sweep") / "results.parquet").write_bytes(b"garbage")
    assert sweep_into(here) == 0 and "3 done already" in here.log  # resume reads the batches, not the table
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def test_a_lost_batch_is_recomputed(here, reference):
    assert sweep_into(here) == 0
    lost = batches(here)[0]
    for path in [lost, *(here.dir("sweep") / TRACES).glob(f"*/{lost.name}")]:
        path.unlink()
    assert sweep_into(here) == 0 and "2 done already" in here.log
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


@pytest.mark.parametrize("content", ["", "garbage", f"{2**40} 1 {os.uname().nodename}"])
def test_a_garbage_or_dead_claim_is_taken_over(tmp_path, content):
    """An empty claim (a kill between create and write), garbage, or a pid that is no process."""
    claim = Claim(tmp_path, "k")
    claim.path.parent.mkdir(parents=True)
    claim.path.write_text(content)
    old = time.time() - store.CLAIM_STALE_S - 1  # an empty one is taken once it is old
    os.utime(claim.path, (old, old))
    assert Claim(tmp_path, "k").take() is None


def test_a_claim_of_an_exited_process_is_taken_over(tmp_path):
    claim = Claim(tmp_path, "k")
    claim.path.parent.mkdir(parents=True)
    claim.path.write_text(f"{dead_pid()} 1 {os.uname().nodename}")
    assert Claim(tmp_path, "k").take() is None


def test_a_half_written_progress_line_is_taken_when_whole(tmp_path):
    """A worker's tally line read while it is being written counts once, when it is whole."""
    import threading

    from pipelines.engine.progress import Progress

    seen = []
    progress = Progress(2, stream=open(os.devnull, "w"))
    progress.listeners.append(seen.extend)
    follow = threading.Thread(target=progress.follow, args=(tmp_path, 0.02))
    follow.start()
    tally = tmp_path / "host-1"
    tally.write_text('{"point": "a", "status": "ok"}\n{"point": "b", "sta')
    time.sleep(0.2)
    assert [p["point"] for p in seen] == ["a"] and progress.done == 1
    with open(tally, "a") as f:
        f.write('tus": "ok"}\n')
    time.sleep(0.2)
    progress.stop_following()
    follow.join(timeout=5)
    assert [p["point"] for p in seen] == ["a", "b"] and progress.done == 2


def test_a_sweep_view_that_cannot_be_written_costs_no_point(here, reference):
    (here.dir("sweep") / "sweep.rrd").mkdir(parents=True)  # a folder in the file's place
    assert sweep_into(here, "record.sweep_view=true") == 0
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def test_a_full_disk_for_the_sweep_view_is_said_once_and_costs_no_point(here, monkeypatch, reference):
    """sweep.rrd is encoded in memory and renamed into place: ENOSPC there stops the view with
    one line within the sweep (rerun's file sink hung at close), and leaves no part of a file."""
    import errno

    import atpid.files

    real_open = open

    def full(path, mode="r", *a, **k):
        if "w" in mode and "sweep.rrd" in str(path):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real_open(path, mode, *a, **k)

    monkeypatch.setattr(atpid.files, "open", full, raising=False)
    assert sweep_into(here, "record.sweep_view=true") == 0
    assert here.log.count("sweep view: stopped (OSError: [Errno 28] No space left on device") == 1
    assert not list(here.dir("sweep").glob("*sweep.rrd*"))
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def test_a_sweep_view_that_fails_mid_sweep_says_so_once(here, monkeypatch, reference):
    from pipelines.engine import live_view as sweep_view

    def broken(self, *point):
        raise RuntimeError("viewer gone")

    monkeypatch.setattr(sweep_view.SweepView, "_add", broken)
    assert sweep_into(here, "record.sweep_view=true") == 0
    assert here.log.count("sweep view: stopped (RuntimeError: viewer gone)") == 1
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def test_leftovers_of_a_killed_sweep_are_ignored(here, reference):
    """A killed sweep's progress folder, a merge's temporary and a batch's temporary."""
    out = here.dir("sweep")
    killed = out / ".progress" / str(dead_pid())
    killed.mkdir(parents=True)
    (killed / "host-1").write_text('{"half a li')
    (out / f".results.parquet.{dead_pid()}.tmp").write_bytes(b"x")
    assert sweep_into(here) == 0
    assert not list(out.glob(".*.tmp"))
    pdt.assert_frame_equal(comparable(here.table("sweep")), comparable(reference))


def failing_merge(here, monkeypatch, capsys, code: int, reason: str) -> str:
    """A sweep whose merged table cannot be written (``OSError(code, reason)``): it exits 3;
    what it printed on stderr."""
    written = store.write_table

    def write(frame, path, *args, **kw):
        if path.name == "results.parquet":
            raise OSError(code, reason, str(path))
        return written(frame, path, *args, **kw)

    with monkeypatch.context() as failing:  # (not monkeypatch.undo(): that would undo the fixture's chdir)
        failing.setattr(store, "write_table", write)
        assert sweep_into(here) == INCOMPLETE
    return capsys.readouterr().err


def test_a_full_disk_at_the_merge_is_one_line_and_exit_3(here, monkeypatch, capsys):
    err = failing_merge(here, monkeypatch, capsys, errno.ENOSPC, "No space left on device")
    assert "no space left on the device" in err and "Traceback" not in err
    assert sweep_into(here) == 0 and "3 done already" in here.log  # the batches were kept


def test_a_fault_of_the_environment_during_a_sweep_is_one_line_and_exit_3(here, monkeypatch, capsys):
    """An OSError other than a full disk or a read-only place (here an I/O error at the merge)
    is one line naming the file, exit 3, no traceback; the batches stay."""
    err = failing_merge(here, monkeypatch, capsys, errno.EIO, "Input/output error")
    assert "Traceback" not in err and err.strip().splitlines()[-1].endswith("results.parquet: Input/output error")
    assert sweep_into(here) == 0 and "3 done already" in here.log


def test_a_report_without_its_sweeps_config_or_a_trace_still_draws(here, capsys):
    """An unreadable .hydra/config.yaml gives the default figures; a lost trace costs only its
    figure, with a warning."""
    from pipelines import report

    assert here("+case=case_1", *SMALL, "name=one") == 0
    (here.dir("one") / ".hydra" / "config.yaml").write_text("{{ not yaml")
    for path in (here.dir("one") / TRACES / "tuning_candidates").glob("*"):
        path.write_bytes(b"garbage")
    report.main([str(here.dir("one")), "--out", str(here.root / "r")])
    err = capsys.readouterr().err
    assert "figure drawn without a trace that cannot be read" in err
    assert (here.root / "r" / "summary.md").exists() and not (here.root / "r" / "fig24_tuning_candidates.png").exists()


def test_a_read_only_sweep_folder_is_one_line_and_exit_3_and_a_finished_one_writes_nothing(here, capsys, monkeypatch):
    """A finished sweep run again writes nothing at all (so a read-only folder is no
    obstacle); a sweep with points to compute into a folder that cannot be written: one line
    naming the folder, exit 3, no traceback."""
    import errno
    import pathlib

    args = [*POINTS, *small(), *EACH_ITS_OWN_BATCH, "name=sweep"]
    out = here.dir("sweep")
    assert here(*args) == 0
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    assert here(*args) == 0
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before  # nothing written

    def read_only(path, *a, **k):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    for name in ("write_text", "mkdir", "write_bytes"):
        monkeypatch.setattr(pathlib.Path, name, read_only)
    monkeypatch.setattr(os, "replace", read_only)
    capsys.readouterr()
    assert here(*args) == 0  # still done: nothing to write
    assert here("amplitude=0.01,0.013", *small(), "name=sweep") == 3
    err = capsys.readouterr().err
    assert err.startswith("error: cannot write into the sweep's folder") and "Read-only file system" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
