"""The benchmark program: every section it has is offered and runs by name."""

import pytest

from pipelines.benchmark import SECTIONS
from pipelines.benchmark.__main__ import main


def test_every_section_module_registers_its_section(capsys):
    """``--only`` offers each module's section (an import that a tidy-up drops leaves none)."""
    with pytest.raises(SystemExit):
        main(["--help"])
    shown = capsys.readouterr().out
    for name in (
        "checking",
        "integrator",
        "compile",
        "pca",
        "search",
        "sweep",
        "closed_loop",
        "scale",
        "predictor",
        "maps",
        "lifecycle",
        "contact",
    ):
        assert name in SECTIONS and name in shown


def test_an_unknown_section_is_refused_naming_the_choices(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--only", "nope", "--no-write"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--only: unknown section 'nope'" in err and "integrator" in err


def test_the_lifecycle_comparison_names_the_columns_that_differ_and_reads_missing_values_alike():
    """``same``: tables equal but for their timing columns (missing values of every kind
    included) are the same; otherwise it names each column and how many rows differ."""
    import numpy as np
    import pandas as pd

    from pipelines.benchmark.lifecycle import same

    a = pd.DataFrame(
        {
            "job": ["a", "b"],
            "point": ["p", "q"],
            "x": [0.1, float("nan")],
            "note": pd.array(["ok", pd.NA], dtype="string"),
            "wall_s": [1.0, 2.0],
        }
    )
    b = a.assign(wall_s=[3.0, 4.0])
    assert same(a, b) == "True"
    assert same(a, b.assign(x=[0.1, 1.0])) == "False: x (1 rows)"
    one_ulp = float(np.nextafter(0.1, 1.0))  # the comparison is exact
    assert same(a, b.assign(x=[one_ulp, float("nan")], note=["ok", "no"])) == "False: x (1 rows); note (1 rows)"
    assert same(a, b.drop(columns="note")) == "False: only in one: note"


def test_the_work_precision_ladder_takes_its_loosest_rung_as_accurate_as_the_target():
    """Errors that are not monotone in rtol: the first rung at or under the target is taken,
    with every error on the way; a target out of reach ends on the ladder's last rung."""
    from pipelines.benchmark.integrator import loosest_rung

    errors = {1e-5: 8e-5, 1e-6: 2e-5, 1e-7: 3e-6, 1e-8: 2e-5, 1e-9: 1e-7}
    ladder = list(errors)
    assert loosest_rung(ladder, lambda r: (errors[r], f"run {r:g}"), 3e-6) == (1e-7, [8e-5, 2e-5, 3e-6], "run 1e-07")
    rung, seen, run = loosest_rung(ladder, lambda r: (errors[r], r), 1e-8)
    assert rung == run == 1e-9 and seen == list(errors.values())


def test_the_contact_clock_of_the_contact_section_is_the_hertz_contact():
    """Without damping, a floor contact in the section's clock lasts the two-body Hertz time
    2.868 (m_red^2 / (R E^2 v))^(1/5) and separates at the closing speed (the beam's spring and
    gravity are slow on 0.3 ms). With the paper's damping the force falls to zero at a positive
    overlap, where the motion is smooth in sigma: steps of one size converge fast on it."""
    from scipy.integrate import solve_ivp

    import atpid
    from pipelines.benchmark.contact import contact_clock

    speed, span = 1.0, (0.0, 0.01**0.25)

    def contact(plant, **steps):
        rhs, force_zero = contact_clock(plant)
        x_s = plant.beam_equilibrium
        sol = solve_ivp(rhs, span, [x_s, 0.0, x_s, -speed], method="DOP853", events=force_zero, **steps)
        (s_end,), (y_end,) = sol.t_events[0], sol.y_events[0]
        return s_end, y_end[1] - y_end[3]

    undamped = atpid.Plant(grain_mass=0.1, contact_damping_factor=0.0)
    m_red = undamped.beam_mass * undamped.grain_kg / (undamped.beam_mass + undamped.grain_kg)
    hertz = 2.868 * (m_red**2 / (undamped.grain_radius * undamped.effective_youngs**2 * speed)) ** 0.2
    s_end, rate = contact(undamped, rtol=1e-12, atol=1e-18)
    assert s_end**4 == pytest.approx(hertz, rel=2e-3)
    assert rate == pytest.approx(-speed, rel=2e-3)  # separating as fast as it closed

    damped = atpid.Plant(grain_mass=0.1)
    s_end, rate = contact(damped, rtol=1e-12, atol=1e-18)
    assert -speed < rate < 0.0  # it loses energy
    errors = [
        abs(contact(damped, rtol=1.0, atol=1.0, first_step=s_end / n, max_step=s_end / n)[1] - rate) for n in (6, 8, 12)
    ]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-8 * speed, errors
