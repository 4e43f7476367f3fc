"""The round-4 audit (``make audit``): the bad inputs and faults of the reliability issue, as a
user meets them: real commands in a fresh folder, real files, on the code of this checkout.
Not part of the suite (about 3 minutes; every case is also a test, in-process where the
behaviour is the same): it prints each case, its class and its last line, then the counts
that the README's reliability section quotes, and exits 1 unless every case is clear.

Each case: a command (or Python snippet), what a good answer is (exit code; a warning for a key
that is ignored), and the classification of what happened:
  clear   : the expected exit code, no traceback, the error in one line naming the key/file
  raw     : a traceback
  hang    : no answer within the time limit
  loss    : something already written is gone
  silent  : a key ignored without a word (exit 0, no warning)
  poor    : exit code right but message several lines or missing the key
"""

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
WORK = Path(tempfile.mkdtemp(prefix="atpid-audit-"))
LIMIT = 90

results = []


def run(name, argv, expect, needle=None, warn=None, cwd=WORK, timeout=LIMIT, check_loss=None):
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    start = time.perf_counter()
    try:
        p = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        results.append((name, "hang", f">{timeout}s", ""))
        return
    took = time.perf_counter() - start
    out = p.stdout + p.stderr
    if "Traceback" in out:
        kind = "raw"
    elif check_loss is not None and not check_loss():
        kind = "loss"
    elif warn is not None:
        kind = "clear" if (warn in out and p.returncode == expect) else ("silent" if p.returncode == 0 else "poor")
    elif p.returncode != expect:
        kind = "poor" if p.returncode != 0 else "silent"
    else:
        kind = "clear" if needle is None or needle in out else "poor"
    last = [line for line in out.strip().splitlines() if line.strip()][-1:] or [""]
    results.append((name, kind, f"exit {p.returncode} in {took:.1f}s", last[0][:300]))


def started(name, argv, limit=60):
    """A long sweep: it must start computing (or refuse) within ``limit`` s; then Ctrl-C, which
    must stop it with exit 130 and no traceback."""
    start = time.perf_counter()
    # SIGINT at its default in the child, as in a terminal, even when the audit runs in the background
    ctrl_c = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    p = subprocess.Popen(argv, cwd=WORK, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, preexec_fn=ctrl_c)
    lines, began = [], None
    for line in p.stdout:
        lines.append(line)
        if "to compute on" in line or "error:" in line:
            began = time.perf_counter() - start
            break
        if time.perf_counter() - start > limit:
            break
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    text = "".join(lines) + out
    if began is None:
        results.append((name, "hang", f"> {limit} s", ""))
    elif "Traceback" in text:
        results.append((name, "raw", f"started in {began:.1f}s", ""))
    else:
        results.append(
            (
                name,
                "clear" if p.returncode == 130 else "poor",
                f"started in {began:.1f}s, exit {p.returncode}",
                text.strip().splitlines()[-1][:200],
            )
        )


def sweep(*args):
    return [PY, "-m", "pipelines.sweep", *args]


def py(code):
    """An API call as a user's script makes it: a ValueError is the API's clear answer."""
    wrapped = (
        "import sys\ntry:\n"
        + "".join(f"    {line}\n" for line in code.split("; "))
        + ("except ValueError as exc:\n    print('ValueError:', exc); sys.exit(1)\n")
    )
    return [PY, "-c", wrapped]


def main():
    os.chdir(WORK)
    small = ["sim.duration=2", "control.duration=3"]
    # a small map for the tools (a decision sweep), and a small results folder
    subprocess.run(
        [PY, "-m", "pipelines.sweep", "+experiment=design_map_small", "name=map", "-m"],
        cwd=WORK,
        check=True,
        capture_output=True,
    )
    m = WORK / "data/sweeps/map"

    # --- train_predictor ---------------------------------------------------------------------
    tp = [PY, "-m", "pipelines.studies.train_predictor"]
    bad = WORK / "badmap"
    shutil.copytree(m, bad)
    (bad / "results.parquet").write_bytes(b"PAR1 not really")
    run("train: corrupt results.parquet", [*tp, str(bad), "--heldout", "0"], 3, needle="results.parquet")
    run("train: --heldout 1e9", [*tp, str(m), "--heldout", "1000000000"], 2, needle="--heldout")
    run("train: --heldout 1000000", [*tp, str(m), "--heldout", "1000000"], 2, needle="--heldout", timeout=60)
    run("train: --out existing directory", [*tp, str(m), "--heldout", "0", "--out", str(WORK)], 2, needle="--out")
    run("train: --out /dev/full", [*tp, str(m), "--heldout", "0", "--out", "/dev/full"], 2, needle="/dev/full")
    run("train: --out in /proc", [*tp, str(m), "--heldout", "0", "--out", "/proc/x/p.npz"], 3, needle="/proc")
    garbage = WORK / "garbage"
    shutil.copytree(m, garbage)
    cfgs = list(garbage.rglob("config.yaml"))
    for c in cfgs:
        c.write_text("{{{: : [\n")
    run("train: garbage .hydra/config.yaml", [*tp, str(garbage), "--heldout", "0"], 3, needle="config.yaml")
    run("train: not a folder", [*tp, str(WORK / "nope"), "--heldout", "0"], 2, needle="nope")

    # --- report ------------------------------------------------------------------------------
    rp = [PY, "-m", "pipelines.report"]
    for dpi in ("100000", "5000", "1"):
        run(f"report: --dpi {dpi}", [*rp, str(m), "--dpi", dpi], 2, needle="--dpi")
    run("report: --out /proc", [*rp, str(m), "--out", "/proc/x"], 3, needle="/proc")
    run("report: --out /dev/full", [*rp, str(m), "--out", "/dev/full/x"], 3)

    # --- collect ------------------------------------------------------------------------------
    co = [PY, "-m", "pipelines.tools.collect"]
    run("collect: a folder that is no sweep", [*co, str(WORK / "nope")], 2, needle="nope")
    run("collect --list", [*co, "--list", str(m)], 0)
    run("collect --migrate on a current folder", [*co, "--migrate", str(m)], 0)

    # --- HeightPredictor.load ----------------------------------------------------------------------
    shipped = ROOT / "atpid/learned/predictors/paper.npz"
    data = shipped.read_bytes()
    (WORK / "trunc.npz").write_bytes(data[: len(data) // 2])
    (WORK / "ten.npz").write_bytes(data[:10])
    load = "import atpid; p = atpid.HeightPredictor.load('{0}'); print(p.predict(0.02, 0.1, 9.81))"
    for f in ("trunc.npz", "ten.npz"):
        run(f"load: {f}", py(load.format(WORK / f)), 1, needle=f)

    # --- sweep: bad input, failed rows, ignored keys, messages --------------------------------------
    cases = [
        ("sweep: ~amplitude", sweep("~amplitude"), 2, "amplitude", None),
        ("sweep: A=2**1024", sweep("amplitude=" + str(2**1024)), 2, "amplitude", None),
        ("sweep: sim.max_steps=1 -m", sweep("sim.max_steps=1", "-m"), 2, "sim.max_steps", None),
        ("sweep: amplitude=1e-300 -m", sweep("amplitude=1e-300", "-m"), 2, "amplitude", None),
        ("sweep: grain_mass=1e-300", sweep("grain_mass=1e-300"), 2, "grain_mass", None),
        ("sweep: sim.max_step=1e-12", sweep("sim.max_step=1e-12"), 2, "sim.max_step", None),
        ("sweep: sim.duration=1e-9", sweep("sim.duration=1e-9", "control_mode=closed"), 2, "sim.duration", None),
        (
            "sweep: pca.cm_duration=1e-3",
            sweep("pca.cm_duration=1e-3", "control_mode=decision"),
            2,
            "pca.cm_duration",
            None,
        ),
        (
            "sweep: fixed h=0.39 duration 20000 (a failed row)",
            sweep("control_mode=fixed", "height=0.39", "sim.duration=20000"),
            5,
            "raise sim.max_steps",
            None,
        ),
        ("sweep: a -m b", sweep("grain_mass=0.1,0.2", "-m", "sim.duration=abc"), 2, "sim.duration=abc", None),
        ("sweep: height=1000 under model", sweep("height=1000", "control_mode=decision"), 0, None, "height=1000"),
        ("sweep: height=0.3 under decision", sweep("height=0.3", "control_mode=decision"), 0, None, "height=0.3"),
        (
            "sweep: record.rerun under decision",
            sweep("record.rerun=true", "control_mode=decision"),
            0,
            None,
            "record.rerun=true",
        ),
        (
            "sweep: learned under closed",
            sweep("pca.start=learned", "control_mode=closed", *small),
            0,
            None,
            "pca.start=learned",
        ),
        (
            "sweep: learned + measure=paper",
            sweep("pca.start=learned", "objective.measure=paper", "control_mode=decision"),
            0,
            None,
            "objective.measure=paper",
        ),
        (
            "sweep: sweep_view single run",
            sweep("record.sweep_view=true", "control_mode=closed", *small),
            0,
            None,
            "record.sweep_view=true",
        ),
        (
            "sweep: record.mode=live no rerun",
            sweep("record.mode=live", "control_mode=closed", *small),
            0,
            None,
            "record.mode=live",
        ),
        (
            "sweep: cpus_per_task=0",
            sweep("hydra/launcher=slurm", "hydra.launcher.cpus_per_task=0", "-m"),
            2,
            "cpus_per_task",
            None,
        ),
        ("sweep: +hydra.launcher.foo=1", sweep("+hydra.launcher.foo=1", "-m"), 2, "foo", None),
        ("sweep: design_map without -m", sweep("+experiment=design_map"), 2, "-m", None),
        ("sweep: design_map,smoke -m", sweep("+experiment=design_map,smoke", "-m"), 2, "experiment", None),
        ("sweep: amplitude=abc", sweep("amplitude=abc"), 2, "could not be converted", None),
        ("sweep: grain_mass=abc -m", sweep("grain_mass=abc", "-m"), 2, "could not be converted", None),
        ("sweep: sim.max_steps=1.5", sweep("sim.max_steps=1.5"), 2, "sim.max_steps", None),
        ("sweep: pca.max_iterations=2.5", sweep("pca.max_iterations=2.5"), 2, "pca.max_iterations", None),
        ("sweep: record.rerun=maybe", sweep("record.rerun=maybe"), 2, "record.rerun", None),
        ("sweep: sensor.seed=1.5", sweep("sensor.seed=1.5"), 2, "sensor.seed", None),
        ("sweep: n_jobs_inner=0", sweep("n_jobs_inner=0"), 2, "n_jobs_inner", None),
        ("sweep: plant.foo=1", sweep("plant.foo=1"), 2, "plant.foo", None),
        (
            "sweep: hydra.sweeper.max_batch_size=0",
            sweep("hydra.sweeper.max_batch_size=0", "-m"),
            2,
            "max_batch_size",
            None,
        ),
        ("sweep: plant.stifness=500", sweep("plant.stifness=500"), 2, "stiffness", None),
        ("sweep: grain_mass=0.1, -m", sweep("grain_mass=0.1,", "-m"), 2, "grain_mass", None),
        (
            "sweep: bad connect_url",
            sweep("record.connect_url=rerun+http://[::1:9876/proxy"),
            2,
            "record.connect_url",
            None,
        ),
        (
            "sweep: transient_periods=1e6",
            sweep("objective.transient_periods=1000000", "control_mode=decision"),
            2,
            "objective.transient_periods",
            None,
        ),
        (
            "sweep: model_stiffness_error + learned",
            sweep("control.model_stiffness_error=0.1", "pca.start=learned"),
            2,
            "control.model_stiffness_error",
            None,
        ),
        (
            "sweep: local timeout_min=0",
            sweep("hydra/launcher=local", "hydra.launcher.timeout_min=0", "-m"),
            2,
            "timeout_min",
            None,
        ),
        (
            "sweep: 2e5+1 seeds refused",
            sweep("sensor.seed=range(0,200001)", "control_mode=decision", "-m"),
            2,
            "200,000",
            None,
        ),
    ]
    for name, argv, expect, needle, warn in cases:
        run(name, argv, expect, needle=needle, warn=warn)
    for name, argv in (
        (
            "sweep: 1e5 seeds start (or refuse) within 60 s",
            sweep("sensor.seed=range(0,100000)", "control_mode=decision", "-m", "name=seeds"),
        ),
        (
            "sweep: floating ranges (199,900 as typed) start within 60 s",
            sweep("amplitude=range(0.001,0.101,0.001)", "sensor.seed=range(0,1999)", "-m", "name=fl"),
        ),
    ):
        started(name, argv)

    # --- API -----------------------------------------------------------------------------------
    api = [
        (
            "api: predict_height(frequency=1e-300)",
            "import atpid; p = atpid.Plant(); atpid.predict_height(p, 0.02, frequency=1e-300)",
            "frequency",
        ),
        (
            "api: make_controller('model') 1e-300 grain, its loop",
            "import atpid; p = atpid.Plant(grain_mass=1e-300); "
            "atpid.run_closed_loop(p, atpid.make_controller('model', p), amplitude=0.02)",
            "grain_mass",
        ),
        (
            "api: predict('a')",
            f"import atpid; atpid.HeightPredictor.load('{shipped}').predict('a', 0.1, 9.81)",
            "amplitude",
        ),
        (
            "api: predict(1j)",
            f"import atpid; atpid.HeightPredictor.load('{shipped}').predict(0.02+1j, 0.1, 9.81)",
            "amplitude",
        ),
        ("api: A=2**1024 optimise", "import atpid; atpid.optimise_height(atpid.Plant(), 2**1024)", "amplitude"),
    ]
    for name, code, needle in api:
        run(name, py(code), 1, needle=needle)

    width = max(len(r[0]) for r in results)
    counts = {}
    for name, kind, how, last in results:
        counts[kind] = counts.get(kind, 0) + 1
        print(f"{name:<{width}}  {kind:<6} {how:<18} {last}")
    print(counts)
    shutil.rmtree(WORK, ignore_errors=True)
    sys.exit(0 if set(counts) == {"clear"} else 1)


if __name__ == "__main__":
    main()
