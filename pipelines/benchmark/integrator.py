"""Section "integrator": the Complex Model's integrator (closed-form flight, the default; and
Dormand-Prince everywhere, ``sim.method=dp5``) against the integrator as it was before the
closed form (its kernel loaded from git), scipy's LSODA and RK45, and a fixed-step RK4."""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import atpid
from atpid.decision.objective import steady_amplitude
from atpid.model import complex as complex_model
from atpid.model import reference
from atpid.model.trajectory import Trajectory
from pipelines.benchmark import median_time, section, table

# the integrator before the closed form, as committed: the baseline "today's integrator"
BEFORE = "ca636b1"
# closed-form kernels before four of its changes, each a row beside this one's (under flight):
# the gap's roots and the force's zero bisected; Dormand-Prince in the contact clock; the motion
# after the force's zero stepped by Dormand-Prince; flight's knots spaced for a Hermite reading
BISECTED = "95269db"
CLOCK_DP5 = "a87d1db"
STEPPED_FREE = "4b2bb0f"
HERMITE_KNOTS = "bcf640a"
FLIGHT_BEFORE = (BISECTED, CLOCK_DP5, STEPPED_FREE, HERMITE_KNOTS)
REPO = Path(__file__).resolve().parents[2]


@functools.cache
def _tight() -> atpid.SolverSettings:
    """The reference's solver, built when first used: its rtol is outside the usual range and
    says so (once, when a section measures against it, not at import)."""
    return atpid.SolverSettings(method="dp5", rtol=1e-11, atol=1e-14)


METHODS = ("flight", "dp5")
# the simulate rows' solvers: both methods, and flight without its rests (sim.rest=false)
VARIANTS = {"flight": {}, "dp5": {"method": "dp5"}, "no rest": {"rest": False}}
# (label, mu, A (m), height (m; None: h_pred), run (s), fidelity measured up to (s), fewer repeats)
CASES = [
    ("Case 1", 0.1, 0.02, 0.3922, 5.0, 5.0, False),
    ("Heavy case", 0.3, 0.09, None, 10.0, 1.0, True),
    ("Small amplitude", 0.1, 0.005, None, 10.0, 2.0, True),
    # a small height: the grain rests on the floor and against the ceiling for 6 of the 10 s
    ("Resting grain", 0.3, 0.09, 0.25, 10.0, 2.0, True),
]


def interleaved_medians(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median time of each function, their runs interleaved so that the machine's load falls on
    all alike (this machine is shared)."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(t) for name, t in times.items()}


def _kernel_before(rev: str = BEFORE):
    """The kernel module at ``rev``, loaded from git under its own name (None without git)."""
    try:
        source = subprocess.run(
            ["git", "show", f"{rev}:atpid/model/_kernel.py"], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    folder = Path(tempfile.mkdtemp(prefix="atpid-kernel-before-"))
    path = folder / f"kernel_{rev}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(f"kernel_{rev}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _kernel_call(kernel, plant, amplitude, height, t_end, method, rtol=None):
    """The bare kernel call of ``simulate`` (its arguments as ``simulate`` packs them, the
    integration, no Trajectory): the like for like comparison with the kernel before, which
    reads the parameters it knows (its ``N_PARAMS``)."""
    solver = (
        atpid.SolverSettings(method=method)
        if rtol is None
        else atpid.SolverSettings(method=method, rtol=rtol, atol=rtol * 1e-3)
    )
    args = complex_model.kernel_arguments(
        plant,
        amplitude,
        plant.resonance_hz,
        atpid.HeightSchedule.constant(height),
        solver,
        plant.rest_state(),
        0.0,
        float(t_end),
        complex_model.drive(plant, amplitude, plant.resonance_hz, solver),
    )
    args = args._replace(p=args.p[: kernel.N_PARAMS])
    return lambda: kernel.integrate(*args)


def _amplitude_on_samples(t: np.ndarray, x: np.ndarray, period: float) -> float:
    sel = t >= t[-1] - 2 * period
    return 0.5 * float(x[sel].max() - x[sel].min())


def _onsets_on_samples(plant: atpid.Plant, y: np.ndarray, height: float) -> int:
    """Contact onsets seen on a sampled solution: a gap closing between two samples."""
    floor = y[:, 2] - y[:, 0]
    ceiling = y[:, 0] + height - y[:, 2] - plant.closed_height
    return sum(int(np.sum((g[:-1] >= 0) & (g[1:] < 0))) for g in (floor, ceiling))


def _cold_start() -> tuple[float, float]:
    """Import time and first-call time of atpid.simulate in a fresh process (cache warm)."""
    code = (
        "import time; t0 = time.perf_counter(); import atpid; t1 = time.perf_counter(); "
        "atpid.simulate(atpid.Plant(), 0.02, 0.3922, 5.0); t2 = time.perf_counter(); "
        "print(t1 - t0, t2 - t1)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    imp, first = (float(v) for v in out.stdout.split())
    return imp, first


def _position_error(run, tight, until: float) -> float:
    """Largest position difference (m, both bodies) from the tight run up to ``until`` s."""
    t = np.linspace(run.t0, until, 20001)
    return float(np.abs(run.at(t)[:, [0, 2]] - tight.at(t)[:, [0, 2]]).max())


def _fidelity(run, tight, until: float) -> tuple[str, str]:
    """Largest position difference (m, both bodies) from the tight run up to ``until`` s, and
    of the impact times there (s); "n/a" when the impact counts differ by then."""
    dx = _position_error(run, tight, until)
    mine, theirs = run.impact_times[run.impact_times <= until], tight.impact_times[tight.impact_times <= until]
    dt = f"{np.abs(mine - theirs).max():.1e}" if len(mine) == len(theirs) and len(mine) else "n/a"
    return f"{dx:.1e}", dt


def _integrator_case(label, plant, amplitude, height, t_end, repeats, before, flights, until, rk4=True):
    """The case's table and speed-ups, with the rtol-1e-11 run and the default run it measured
    (the work-precision row measures against the same two)."""
    period = 1 / plant.resonance_hz
    t_ref, y_ref, onsets = reference.solve_scipy(
        plant, amplitude, height, t_end, method="DOP853", rtol=1e-10, atol=1e-12, events=True
    )
    # the steady amplitude and the fidelity measures on a continuous solution at rtol 1e-11
    tight = atpid.simulate(plant, amplitude, height, t_end, solver=_tight())
    ref_amp = steady_amplitude(tight)
    rows = []

    def agrees_until(t, x):
        """Time until the beam departs from the reference by 1 mm."""
        off = np.abs(np.interp(t_ref, t, x) - y_ref[:, 0]) > 1e-3
        return f"{t_ref[np.argmax(off)]:.2f}" if off.any() else f"{t_end:g} (whole run)"

    def row(name, seconds, amp, n_imp, until_1mm, fidelity=("", ""), note=""):
        """A table row; ``amp`` None for the kernel-only rows, which have no amplitude of their own."""
        per_impact = f"{1e6 * seconds / n_imp:.1f}" if n_imp else ""
        rows.append(
            [
                name,
                f"{1e3 * seconds:.3f}",
                per_impact,
                "" if amp is None else f"{amp:.5f}",
                "" if amp is None else f"{100 * (amp / ref_amp - 1):+.3f}",
                n_imp,
                *fidelity,
                until_1mm,
                note,
            ]
        )

    solvers = {m: atpid.SolverSettings(**kw) for m, kw in VARIANTS.items()}
    runs = {m: atpid.simulate(plant, amplitude, height, t_end, solver=s) for m, s in solvers.items()}  # warm-up
    fns = {m: (lambda s=s: atpid.simulate(plant, amplitude, height, t_end, solver=s)) for m, s in solvers.items()}
    # each kernel row's call: this code's under both methods, the kernel before (dp5's, under
    # dp5) and the closed-form ones before four of its changes (``flights``, under flight)
    kernels = {f"kernel {m}": _kernel_call(complex_model.K, plant, amplitude, height, t_end, m) for m in METHODS}
    if before is not None:
        kernels[f"kernel at {BEFORE}"] = _kernel_call(before, plant, amplitude, height, t_end, "dp5")
    for rev, kernel in flights.items():
        kernels[f"kernel at {rev}"] = _kernel_call(kernel, plant, amplitude, height, t_end, "flight")
    for fn in kernels.values():
        fn()  # compile or load
    times = interleaved_medians({**fns, **kernels}, repeats)
    names = {
        "flight": "atpid.simulate, closed-form flight and rests (default), rtol 1e-5",
        "dp5": "atpid.simulate, sim.method=dp5, rtol 1e-5",
        "no rest": "atpid.simulate, flight with sim.rest=false, rtol 1e-5",
    }
    for m in VARIANTS:
        tr = runs[m]
        row(
            names[m],
            times[m],
            steady_amplitude(tr),
            len(tr.impacts),
            agrees_until(t_ref, tr.at(t_ref)[:, 0]),
            _fidelity(tr, tight, until),
            f"{tr.n_steps} steps",
        )
    for name, fn in kernels.items():
        n_imp = len(fn()[9])  # its own run's impacts: in the chaotic case kernels part
        row(f"{name} (the kernel call alone)", times[name], None, n_imp, "", note="bare kernel: packing + integrate")
    for method in ("LSODA", "RK45"):
        secs, (t, y, _) = median_time(
            lambda m=method: reference.solve_scipy(plant, amplitude, height, t_end, method=m, rtol=1e-6),
            3,
        )
        times[method] = secs
        row(
            f"scipy {method} rtol 1e-6 (Python RHS)",
            secs,
            _amplitude_on_samples(t, y[:, 0], period),
            _onsets_on_samples(plant, y, height),
            agrees_until(t, y[:, 0]),
            note=f"{len(t)} steps",
        )
    if rk4:
        reference.solve_rk4(plant, amplitude, height, 0.01)  # compile
        secs, (t, y) = median_time(lambda: reference.solve_rk4(plant, amplitude, height, t_end, dt=1e-6), 3)
        times["RK4"] = secs
        row(
            "numba RK4, fixed dt = 1e-6 s",
            secs,
            _amplitude_on_samples(t, y[:, 0], period),
            _onsets_on_samples(plant, y, height),
            agrees_until(t, y[:, 0]),
        )
    rows.append(
        ["reference: scipy DOP853 rtol 1e-10 + events", "", "", f"{ref_amp:.5f}", "", len(onsets), "", "", "", ""]
    )
    header = [
        "solver",
        "median ms",
        "µs per impact",
        "steady amplitude (m)",
        "vs ref. %",
        "impacts",
        f"max position error to {until:g} s (m)",
        f"max impact-time error to {until:g} s (s)",
        "within 1 mm until (s)",
        "note",
    ]
    text = f"**{label}**\n\n" + table(header, rows) + "\n\n"
    flight = times["flight"]
    ratios = [
        f"LSODA / flight = **{times['LSODA'] / flight:.0f}×**",
        f"RK45 / flight = {times['RK45'] / flight:.0f}×",
        f"dp5 / flight = **{times['dp5'] / flight:.2f}×**",
        f"flight without rests / flight = **{times['no rest'] / flight:.2f}×**",
        f"kernel dp5 / kernel flight = {times['kernel dp5'] / times['kernel flight']:.2f}×",
    ]
    for rev in (BEFORE, *FLIGHT_BEFORE):
        if f"kernel at {rev}" in times:
            ratios.append(
                f"kernel at {rev} / kernel flight = **{times[f'kernel at {rev}'] / times['kernel flight']:.2f}×**"
            )
    if rk4:
        ratios.append(f"RK4 / flight = **{times['RK4'] / flight:.0f}×**")
    return text + "Speed-up: " + ", ".join(ratios) + "\n", tight, runs["flight"]


# the rtol ladder (steps of about 2) on which the integrator before is tightened until it is as
# accurate as flight: its loosest rung that is, which favours the baseline (its error is not
# monotone in rtol: a rung can be lucky)
LADDER = tuple(m * 10.0**e for e in range(-5, -10, -1) for m in (1.0, 0.5, 0.2))


def loosest_rung(ladder, measure, target):
    """Walk ``ladder`` (loose to tight) until ``measure(rung)``, an (error, result) pair, gives
    an error no larger than ``target``: (that rung or the ladder's last, the errors measured on
    the way, its result)."""
    errors = []
    for rung in ladder:
        error, result = measure(rung)
        errors.append(error)
        if error <= target:
            break
    return rung, errors, result


def _kernel_run(kernel, run, plant, amplitude, height, t_end, method, rtol=None) -> Trajectory:
    """A kernel's own run of the case for its dense output (``at``) and impact times: ``run``,
    this code's run of it, with the kernel's knots and impacts in place of its own (what those
    two read), read between its knots by Hermite as that kernel's code read them."""
    _, _, _, _, _, kt, ky, kf, km, imp, _ = _kernel_call(kernel, plant, amplitude, height, t_end, method, rtol)()
    return dataclasses.replace(
        run, knots_t=kt, knots_y=ky, knots_f=kf, knots_mode=km, impact_records=imp, closed_forms=None
    )


def _equal_accuracy(plant, amplitude, height, t_end, until, repeats, before, tight, default) -> list[str]:
    """A work-precision row: the flight kernel at the default rtol (its run ``default``) against
    the kernel before at the loosest rtol of ``LADDER`` whose position error (to ``until``, of
    its own run, from the rtol-1e-11 run ``tight``) is no larger."""
    target = _position_error(default, tight, until)

    def measure(rtol):
        run = _kernel_run(before, default, plant, amplitude, height, t_end, "dp5", rtol)
        return _position_error(run, tight, until), run

    rtol, errors, _ = loosest_rung(LADDER, measure, target)
    error = errors[-1]
    mine = _kernel_call(complex_model.K, plant, amplitude, height, t_end, "flight")
    theirs = _kernel_call(before, plant, amplitude, height, t_end, "dp5", rtol=rtol)
    mine()
    times = interleaved_medians({"flight": mine, "before": theirs}, repeats)
    return [
        f"{target:.1e}",
        f"{errors[0]:.1e} ({errors[0] / target:.0f}x)",
        f"{rtol:g}" + ("" if error <= target else " (the ladder's end)"),
        f"{error:.1e}",
        f"{1e3 * times['flight']:.3f}",
        f"{1e3 * times['before']:.3f}",
        f"**{times['before'] / times['flight']:.2f}×**",
    ]


def _kernel_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median, over ``repeats`` calls of ``fn``, of the time spent within one call in the
    kernel's calls (``K.integrate`` wrapped in a timer for this pass alone): the rest of the
    call is its Python."""
    kernel = complex_model.K.integrate
    spent = [0.0]

    def timed(*args):
        start = time.perf_counter()
        try:
            return kernel(*args)
        finally:
            spent[0] += time.perf_counter() - start

    per_call = []
    complex_model.K.integrate = timed
    try:
        for _ in range(repeats):
            spent[0] = 0.0
            fn()
            per_call.append(spent[0])
    finally:
        complex_model.K.integrate = kernel
    return statistics.median(per_call)


def _decisions(repeats: int) -> str:
    """One decision from the learned start and from the PCA loop, on one core, per solver variant."""
    points = [(0.1, 0.02), (0.3, 0.09), (0.1, 0.005), (0.2, 0.05)]
    rows = []
    for start in ("learned", "pca"):
        fns = {}
        for variant, kw in VARIANTS.items():
            settings = atpid.DecisionSettings(atpid.PCASettings(start=start), solver=atpid.SolverSettings(**kw))
            for mu, amp in points:
                plant = atpid.Plant(grain_mass=mu)
                fns[(variant, mu, amp)] = lambda p=plant, a=amp, s=settings: atpid.optimise_height(p, a, s)
        for fn in fns.values():
            fn()  # warm-up
        times = interleaved_medians(fns, repeats)
        for mu, amp in points:
            cms = {m: fns[(m, mu, amp)]().cm_runs for m in VARIANTS}
            in_kernel = _kernel_ms(fns[("flight", mu, amp)], repeats)
            rows.append(
                [
                    start,
                    f"{mu:g}",
                    f"{amp:g}",
                    *(f"{1e3 * times[(m, mu, amp)]:.1f}" for m in VARIANTS),
                    f"{1e3 * in_kernel:.1f}",
                    f"{times[('dp5', mu, amp)] / times[('flight', mu, amp)]:.2f}",
                    f"{times[('no rest', mu, amp)] / times[('flight', mu, amp)]:.2f}",
                    " / ".join(str(cms[m]) for m in VARIANTS),
                ]
            )
    header = [
        "start",
        "mu",
        "A (m)",
        "flight ms",
        "dp5 ms",
        "flight without rests ms",
        "of flight's: the kernel's calls ms",
        "dp5 / flight",
        "without rests / flight",
        "CM runs (flight / dp5 / without rests)",
    ]
    return (
        "**One decision (`optimise_height`), one core, median of interleaved repeats** (the kernel's calls: "
        "their time within one flight decision, median of as many calls again, in a pass of its own; the rest of "
        "the decision is its Python: the runs' set-up and measure, the search, the record)\n\n"
        + table(header, rows)
        + "\n"
    )


@section("integrator")
def bench_integrator(args) -> str:
    parts = ["## Complex Model integrator (issues: Foundation; Free flight in closed form)\n"]
    before = _kernel_before(BEFORE)
    flights = {rev: kernel for rev in FLIGHT_BEFORE if (kernel := _kernel_before(rev)) is not None}
    accuracy_rows = []  # the work-precision table's, when the kernel before is there
    few_repeats = max(3, args.repeats // 3)
    for name, mu, amplitude, height, t_end, until, few in CASES:
        plant = atpid.Plant(grain_mass=mu)
        h = height or atpid.predict_height(plant, atpid.simplified_amplitude(plant, amplitude))
        label = f"{name}: A = {amplitude:g} m, mu = {mu:g}, h = {'' if height else 'h_pred = '}{h:.4f} m, {t_end:g} s"
        repeats = few_repeats if few else args.repeats
        rk4 = name == "Case 1" or (name == "Heavy case" and not args.quick)
        text, tight, default = _integrator_case(
            label, plant, amplitude, h, t_end, repeats, before, flights, until=until, rk4=rk4
        )
        parts.append(text)
        if before is not None:
            accuracy = _equal_accuracy(plant, amplitude, h, t_end, until, few_repeats, before, tight, default)
            accuracy_rows.append([name, *accuracy])
    parts.append(
        "At h_pred the heavy case is in the irregular regime of the paper's Fig. 19: the motion is chaotic, "
        "so any two solvers (the reference at rtol 1e-10 against itself at 1e-11 included) part by 1 mm "
        "after a few seconds and the last-two-period amplitude is one draw of a fluctuating quantity. "
        "There the speed and the time the solvers stay within 1 mm of the reference are the comparison, "
        "not the amplitude; the position and impact-time errors are taken over its first second only. "
        "The resting grain, at a small height, rests on the floor and against the ceiling for most of its "
        "run: its rows measure the slaved rest (`sim.rest`) against the overlap integrated. "
        "The errors are against atpid at rtol 1e-11 under `sim.method=dp5` (the same model; the scipy "
        "reference agrees with it to its own tolerance). The kernel rows time the bare integration "
        f"(the knot store of the kernel at {BEFORE} cost ~190 ns a call, more than a Dormand-Prince step: "
        "it is inlined now, which the dp5 kernel row shares). The kernel at "
        f"{BISECTED} is the closed-form integrator with the gap's roots and the contact force's zero "
        "bisected, and every wall out of contact probed at each contact step: its row measures the "
        "Illinois root finding and the clear-gap bound. The kernel at "
        f"{CLOCK_DP5} stepped each contact by adaptive Dormand-Prince in the contact clock: its row measures "
        "the DOP853 steps of one size that step it now, the force continued past its zero. The kernel at "
        f"{STEPPED_FREE} stepped the motion after the contact force's zero by Dormand-Prince: its row "
        "measures that motion in closed form, to the release located on it. The kernel at "
        f"{HERMITE_KNOTS} stored flight's knots every (384 rtol)^(1/4)/omega, for the cubic Hermite that "
        "read flight then: its row measures the knots spaced for the quadratures, now that the dense output "
        "reads flight in closed form. Each kernel row's "
        "impacts and µs per impact are its own run's (in the chaotic case the kernels part after a few "
        "seconds).\n"
    )
    if accuracy_rows:
        header = [
            "case",
            "flight error, rtol 1e-5 (m)",
            f"the kernel at {BEFORE}'s, rtol 1e-5 (m)",
            f"rtol at which the kernel at {BEFORE} is as accurate",
            "its error (m)",
            "kernel flight ms",
            f"kernel at {BEFORE} ms",
            "ratio",
        ]
        parts.append(
            f"**At equal accuracy: the kernel at {BEFORE} tightened until its position error (to the "
            "case's fidelity time, against the rtol-1e-11 run) is no larger than flight's at the default**\n\n"
            + table(header, accuracy_rows)
            + "\n\nAt one rtol (the tables above) flight is the more accurate: its contacts are stepped in "
            "the contact clock with the overlap resolved to rtol of itself. This table asks what that "
            "accuracy costs the integrator before; its loosest rung that reaches it is taken.\n"
        )
    parts.append(_decisions(few_repeats))
    imports, first = _cold_start()
    parts.append(
        f"Cold start in a fresh process with numba's cache warm: `import atpid` {imports:.2f} s, "
        f"first `simulate` of case 1 {first:.2f} s (the first run after a change of the kernel compiles "
        "it, about 20-30 s, once).\n"
    )
    return "\n".join(parts)
