import math

import numpy as np
import pytest

import atpid
from atpid.control.closed_loop import Excitation, Sensor, SensorSettings, closed_damper_run, run_closed_loop
from atpid.control.controllers import (
    ClosedController,
    ControlSettings,
    FixedController,
    MeasuredResponseController,
    ModelBasedController,
    SearchController,
)
from atpid.model import _kernel as K

SHORT = ControlSettings(duration=4.0)


@pytest.fixture(scope="module")
def stand():
    return atpid.Plant(grain_mass=0.2)


def test_chain_without_moves_equals_one_open_loop_run(stand):
    tight = atpid.SolverSettings(rtol=1e-9, atol=1e-12)
    run = run_closed_loop(stand, FixedController(0.15), amplitude=0.01, control=SHORT, solver=tight)
    one = atpid.simulate(stand, 0.01, 0.15, 4.0, solver=tight)
    assert run.commands.empty
    np.testing.assert_allclose(run.trajectory.final_state[[0, 2]], one.final_state[[0, 2]], atol=1e-6)
    np.testing.assert_allclose(run.trajectory.impact_times, one.impact_times, atol=1e-6)
    assert abs(run.trajectory.energy_residual) < 1e-3


def test_closed_controller_is_the_locked_resonance(stand):
    run = run_closed_loop(stand, ClosedController(), amplitude=0.01, control=ControlSettings(duration=12.0))
    assert run.segment_amplitudes()[0] == pytest.approx(atpid.closed_amplitude(stand, 0.01), rel=0.02)


def test_the_closed_reference_in_one_run_a_segment_is_the_ticked_closed_loop(stand):
    """The reference a loop's reductions are taken against: the closed damper run once per
    excitation segment is the closed controller's ticked loop, to the integrator's accuracy."""
    control = ControlSettings(duration=9.0, schedule=[[0.0, 0.01], [3.0, 0.03], [6.0, 0.005]])
    tight = atpid.SolverSettings(rtol=1e-9, atol=1e-12)
    ticked = run_closed_loop(stand, ClosedController(), amplitude=0.01, control=control, solver=tight)
    once = closed_damper_run(stand, amplitude=0.01, control=control)
    np.testing.assert_allclose(once.segment_amplitudes(), ticked.segment_amplitudes(), rtol=2e-5)
    assert [a for a, _ in once.segment_bounds()] == [a for a, _ in ticked.segment_bounds()]
    assert once.trajectory.t_end == ticked.trajectory.t_end == 9.0
    assert list(once.trajectory.amplitude_steps[1]) == [0.01, 0.03, 0.005]
    assert (once.trajectory.knots_mode == K.LOCKED).all()  # grain held at h = 2r
    assert abs(once.trajectory.energy_residual) < 1e-8


def test_measured_controller_moves_by_eq_15_and_damps(stand):
    run = run_closed_loop(stand, MeasuredResponseController(SHORT), amplitude=0.01, control=SHORT)
    assert len(run.commands) >= 2
    period = 1 / stand.resonance_hz
    first = run.commands.iloc[0]
    assert first.t == pytest.approx(3 * period, abs=0.5 * period)  # after three periods of measurement
    # the move takes the actuator's 0.3 s, along the psi ramp
    assert first.t_reached - first.t_apply == pytest.approx(0.3)
    h = run.trajectory.schedule.at(np.array([first.t_apply, first.t_apply + 0.15, first.t_reached]))
    assert h[1] == pytest.approx((h[0] + h[2]) / 2)
    closed = atpid.closed_amplitude(stand, 0.01)
    assert run.segment_amplitudes()[0] < 0.5 * closed


def test_model_controller_commands_once_per_excitation(stand):
    control = ControlSettings(duration=4.0, schedule=[[0.0, 0.01], [2.0, 0.02]])
    ctrl = ModelBasedController(
        stand,
        control,
        atpid.DecisionSettings(atpid.PCASettings(cm_duration=2.0), atpid.TuningSettings(max_iterations=3)),
    )
    run = run_closed_loop(stand, ctrl, amplitude=0.01, control=control)
    assert len(run.commands) == 2  # on start and once after the change
    period = 1 / stand.resonance_hz
    detection, adaptation = run.delays()[0]
    assert detection <= period  # the measured excitation shows the change within a period
    # the decision waits the configured compute delay in simulated time, then the 0.3 s move
    assert adaptation == pytest.approx(detection + control.compute_delay + 0.3, abs=1e-9)
    assert run.commands.delay_s.to_numpy() == pytest.approx(control.compute_delay, abs=1e-12)
    assert [r.amplitude for r in ctrl.results] == pytest.approx([0.01, 0.02], rel=1e-3)


def test_search_controller_keeps_better_heights(stand):
    control = ControlSettings(duration=8.0, search_wait_periods=5)
    run = run_closed_loop(stand, SearchController(control), amplitude=0.01, control=control)
    assert len(run.commands) >= 3
    assert "better" in run.commands.reason.iloc[0]  # anything beats the closed damper
    assert run.segment_amplitudes()[0] < 0.8 * atpid.closed_amplitude(stand, 0.01)
    kept = [r for r in run.commands.reason if "better" in r]
    assert len(kept) >= 1 and any("worse" in r for r in run.commands.reason)  # it turns on a worsening


def test_excitation_changes_at_zero_crossings():
    f = 5.0
    exc = Excitation.build(0.02, [[0.0, 0.02], [1.03, 0.01]], f)
    t_change = exc.changes()[0]
    assert t_change >= 1.03 and math.sin(2 * math.pi * f * t_change) == pytest.approx(0, abs=1e-9)
    assert exc.at(t_change - 1e-6) == 0.02 and exc.at(t_change) == 0.01


def test_stitched_trajectory_carries_the_excitation_schedule(stand):
    control = ControlSettings(duration=2.0, schedule=[[0.0, 0.01], [1.03, 0.02]])
    run = run_closed_loop(stand, ClosedController(), amplitude=0.01, control=control)
    frame = run.trajectory.to_frame()
    f = run.trajectory.frequency
    expected = run.excitation.at_many(frame.t.to_numpy()) * np.sin(2 * np.pi * f * frame.t.to_numpy())
    np.testing.assert_allclose(frame.excitation, expected, atol=1e-12)
    t_change = run.excitation.changes()[0]
    assert run.trajectory.base_amplitude([t_change - 0.01, t_change + 0.01]).tolist() == [0.01, 0.02]


@pytest.mark.parametrize(
    "schedule, key",
    [([[0.0, -0.01]], "amplitude"), ([[0.0, 0.02], [0.0, 0.01]], "increasing"), ([[1.0]], "schedule")],
)
def test_bad_schedule(stand, schedule, key):
    with pytest.raises(ValueError, match=key):
        ControlSettings(schedule=schedule)


def test_non_finite_sensor_samples_are_a_clear_error(stand):
    class BrokenSensor(Sensor):
        def sample(self, run, times):
            values = super().sample(run, times)
            values[-1] = np.nan
            return values

    with pytest.raises(ValueError, match="sensor returned a non-finite sample"):
        run_closed_loop(stand, ClosedController(), amplitude=0.01, control=SHORT, sensor=BrokenSensor(SensorSettings()))


def test_sensor_noise_is_seeded(stand):
    settings = SensorSettings(noise_std=1e-3, seed=3)
    a = run_closed_loop(stand, MeasuredResponseController(SHORT), amplitude=0.01, control=SHORT, sensor=settings)
    b = run_closed_loop(stand, MeasuredResponseController(SHORT), amplitude=0.01, control=SHORT, sensor=settings)
    np.testing.assert_array_equal(a.sensor_x, b.sensor_x)
    clean = run_closed_loop(stand, ClosedController(), amplitude=0.01, control=SHORT)
    assert np.std(a.sensor_x[:50] - clean.trajectory.at(a.sensor_t[:50])[:, 0]) == pytest.approx(1e-3, rel=0.5)


def test_max_speed_lengthens_moves(stand):
    control = ControlSettings(duration=2.0, max_speed=0.1)
    run = run_closed_loop(stand, MeasuredResponseController(control), amplitude=0.01, control=control)
    move = run.commands.iloc[0]
    assert move.t_reached - move.t_apply == pytest.approx(abs(move.height - stand.closed_height) / 0.1)


def test_paper_targets_closed_loop(stand):
    """SPEC §8 targets on the paper's runs (15 s), on the converged solution. At mu = 0.2 the
    grain is irregular and a settle time within 5 % is a draw of the integration error at the
    default rtol 1e-5 (the measured-response controller settles within half the run at 2 of 9
    tolerances between 2e-5 and 5e-7, under either integrator); at rtol 1e-9 both integrators
    agree: measured-response 4.7 s, search 14.3-14.5 s. The model-based controller's one move
    puts the beam where its amplitude keeps fluctuating by more than 5 % (settle 14.5 s under
    both), so its target is the paper's latency (~1.2 s to the ceiling reaching its height)
    and its reduction."""
    control = ControlSettings(duration=15.0)
    solver = atpid.SolverSettings(rtol=1e-9, atol=1e-12)
    closed = run_closed_loop(
        stand, ClosedController(), amplitude=0.01, control=control, solver=solver
    ).segment_amplitudes()[0]
    measured = run_closed_loop(
        stand, MeasuredResponseController(control), amplitude=0.01, control=control, solver=solver
    )
    assert 1 - measured.segment_amplitudes()[0] / closed >= 0.75
    model_1 = run_closed_loop(
        stand,
        ModelBasedController(stand, control),
        amplitude=0.01,
        control=control,
        solver=solver,
    )
    search = run_closed_loop(stand, SearchController(control), amplitude=0.01, control=control, solver=solver)
    settle_search = search.settle_times(control.settle_band)[0]
    assert 2 * measured.settle_times(control.settle_band)[0] <= settle_search
    assert model_1.commands.t_reached.iloc[0] <= 1.2 and len(model_1.commands) == 1
    assert 1 - model_1.segment_amplitudes()[0] / closed >= 0.75
    noisy = run_closed_loop(
        stand,
        MeasuredResponseController(control),
        amplitude=0.01,
        control=control,
        sensor=SensorSettings(noise_std=0.0004),
    )
    assert 1 - noisy.segment_amplitudes()[0] / closed >= 0.70
    plant = atpid.Plant(grain_mass=0.1)
    sched = ControlSettings(duration=15.0, schedule=[[0.0, 0.02], [5.0, 0.01], [10.0, 0.015]])
    ref = run_closed_loop(plant, ClosedController(), amplitude=0.02, control=sched).segment_amplitudes()
    model = run_closed_loop(
        plant,
        ModelBasedController(plant, sched),
        amplitude=0.02,
        control=sched,
    )
    reductions = 1 - np.array(model.segment_amplitudes()) / np.array(ref)
    assert (reductions >= 0.70).all()
    # detection (within a period) + the paper's 0.7 s of computing + the 0.3 s move: ~1.2 s
    assert max(d for _, d in model.delays()) <= 0.7 + 0.3 + 1 / plant.resonance_hz


def test_sweep_row_of_a_closed_loop_mode(stand):
    point = atpid.operating_point.OperatingPoint(
        amplitude=0.01, grain_mass=0.2, control_mode="measured", control=SHORT, sensor=SensorSettings()
    )
    result = atpid.operating_point.run_point(point)
    assert result.status == "ok"
    for key in ("reduction_pct", "max_delay_s", "settle_s", "moves", "steady_amplitude", "closed_amplitude"):
        assert key in result.row
    assert set(result.traces) >= {"commands", "segments", "time_series"}
    assert result.row["reduction_pct"] > 50


def test_a_model_point_decides_once_and_its_closed_loop_applies_that_decision():
    """The row's decision and the closed loop's first are one: the controller, measuring the
    same excitation within its detection threshold, takes the row's h_opt instead of computing
    it again, so the loop commands exactly that height."""
    from atpid.operating_point import OperatingPoint, run_point

    small = dict(pca=atpid.PCASettings(cm_duration=2.0, max_iterations=2), control=ControlSettings(duration=3.0))
    result = run_point(OperatingPoint(amplitude=0.02, grain_mass=0.1, control_mode="model", **small))
    commands = result.traces["commands"]
    assert len(commands) == 1 and "reused" in commands.reason.iloc[0]
    assert commands.height.iloc[0] == result.row["h_opt"] == result.row["final_height"]
    assert commands.compute_s.iloc[0] == 0.0 and result.row["max_decision_delay_s"] == 0.7  # the stand's delay
    # a model 10 % off is a different model: its controller decides for itself
    off = ControlSettings(duration=3.0, model_stiffness_error=0.1)
    other = run_point(OperatingPoint(amplitude=0.02, grain_mass=0.1, control_mode="model", **{**small, "control": off}))
    assert "reused" not in other.traces["commands"].reason.iloc[0]
    assert other.traces["commands"].height.iloc[0] != other.row["h_opt"]


def test_a_grain_whose_contacts_no_step_can_resolve_is_refused_before_the_loop_runs():
    """The command line's contact check, for the API's closed loop too (it ran into the step
    limit at t = 0.78 s and raised RuntimeError)."""
    plant = atpid.Plant(grain_mass=1e-300)
    with pytest.raises(ValueError, match=r"plant.grain_mass=1e-300 at amplitude=0.02: the grain's contacts last"):
        atpid.run_closed_loop(plant, atpid.make_controller("closed", plant), amplitude=0.02)
