"""Section "closed_loop": closed-loop runs and what a rerun recording costs."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

import atpid
from atpid.control.closed_loop import SensorSettings, run_closed_loop
from atpid.control.controllers import ControlSettings, make_controller
from pipelines.benchmark import median_time, section, table

# --- closed loop and recording --------------------------------------------------------------


@section("closed_loop")
def bench_closed_loop(args) -> str:
    from atpid.recording import record, write_recording

    rows = []
    stand = atpid.Plant(grain_mass=0.2)
    control = ControlSettings(duration=15.0)
    closed = run_closed_loop(stand, make_controller("closed", stand, control), amplitude=0.01, control=control)
    x_closed = closed.segment_amplitudes()[0]
    settle = {}
    for mode in ("measured", "model", "search"):
        secs, run = median_time(
            lambda m=mode: run_closed_loop(stand, make_controller(m, stand, control), amplitude=0.01, control=control),
            5,
        )
        amp = run.segment_amplitudes()[0]
        settle[mode] = run.settle_times(control.settle_band)[0]
        rows.append(
            [mode, f"{100 * (1 - amp / x_closed):.1f}", f"{settle[mode]:.2f}", len(run.commands), f"{1e3 * secs:.0f}"]
        )
    noisy = run_closed_loop(
        stand,
        make_controller("measured", stand, control),
        amplitude=0.01,
        control=control,
        sensor=SensorSettings(noise_std=0.0004),
    )
    plant = atpid.Plant(grain_mass=0.1)
    sched = ControlSettings(duration=15.0, schedule=[[0.0, 0.02], [5.0, 0.01], [10.0, 0.015]])
    ref = run_closed_loop(plant, make_controller("closed", plant, sched), amplitude=0.02, control=sched)
    model = run_closed_loop(plant, make_controller("model", plant, sched), amplitude=0.02, control=sched)
    red = 100 * (1 - np.array(model.segment_amplitudes()) / np.array(ref.segment_amplitudes()))
    delays = [d for _, d in model.delays()]
    # recording overhead: a 15 s closed-loop run and a 60 s one, and the floor of an empty file

    overhead = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seconds in (15.0, 60.0):
            length = ControlSettings(duration=seconds)

            def job(length=length):  # the job's simulations: the run and its closed-damper reference
                run = run_closed_loop(stand, make_controller("measured", stand, length), amplitude=0.01, control=length)
                run_closed_loop(stand, make_controller("closed", stand, length), amplitude=0.01, control=length)
                return run

            run_s, run = median_time(job, 5)
            rec_s, _ = median_time(
                lambda run=run: record(run.trajectory, Path(tmp) / "r.rrd", commands=run.commands), 7
            )
            overhead[seconds] = (rec_s, run_s)
        empty_s, _ = median_time(lambda: write_recording(Path(tmp) / "e.rrd", lambda rec: None), 7)
    rec_s, run_s = overhead[15.0]
    rec_60, run_60 = overhead[60.0]
    return (
        "## Closed-loop control and recording (issues: Closed-loop control, Rerun)\n\n"
        "Stand case 1 (A = 0.01 m, μ = 0.2), 15 s from rest with the damper closed; reduction of the steady "
        f"amplitude against the closed damper ({x_closed:.4f} m).\n\n"
        + table(["controller", "reduction %", "settles after (s)", "moves", "median ms per 15 s run"], rows)
        + f"\n\n- measured settles {settle['search'] / settle['measured']:.1f}× sooner than search, model "
        f"{settle['search'] / settle['model']:.1f}× sooner.\n"
        f"- measured with 0.4 mm sensor noise (1 % of the controlled response): "
        f"{100 * (1 - noisy.segment_amplitudes()[0] / x_closed):.1f} % reduction.\n"
        f"- schedule A = 0.02 → 0.01 → 0.015 m (μ = 0.1) with the model-based controller: reductions "
        f"{', '.join(f'{r:.1f}' for r in red)} %, adaptation delays {', '.join(f'{d:.3f}' for d in delays)} s, "
        f"compute per decision {', '.join(f'{1e3 * c:.0f}' for c in model.commands.compute_s)} ms "
        "(paper: 1.2 s delay of which 0.7 s compute).\n"
        f"- recording a 15 s closed-loop run at the default 200 samples/s: {1e3 * rec_s:.1f} ms against "
        f"{1e3 * run_s:.0f} ms for the job's simulations (the run and its closed-damper reference): "
        f"**{100 * rec_s / run_s:.1f} %** more. An empty recording with the default blueprint alone costs "
        f"{1e3 * empty_s:.1f} ms ({100 * empty_s / run_s:.1f} % of the run). A 60 s run: "
        f"{1e3 * rec_60:.1f} ms against {1e3 * run_60:.0f} ms, **{100 * rec_60 / run_60:.1f} %**.\n"
    )
