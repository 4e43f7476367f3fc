"""The paper's sensitivity studies at full size (slow: make test-all)."""

import numpy as np
import pandas as pd
import pytest

from tests.pipelines.conftest import run_sweep


@pytest.fixture(scope="module")
def mass_study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mass")
    proc = run_sweep("+experiment=mass_sensitivity", "control.compute_delay=0.02", "-m", timeout=1200, cwd=folder)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return pd.read_parquet(folder / "data" / "sweeps" / "mass_sensitivity" / "results.parquet")


@pytest.mark.slow
def test_optimal_height_is_linear_in_amplitude(mass_study):
    """Figs. 27a and 28a: h_opt grows linearly with A (slope 1 on log-log) for every mu."""
    for mu, d in mass_study[mass_study.amplitude >= 0.02].groupby("grain_mass"):
        slope = np.polyfit(np.log(d.amplitude), np.log(d.h_opt), 1)[0]
        assert slope == pytest.approx(1.0, abs=0.1), mu


@pytest.mark.slow
def test_efficiency_grows_with_grain_mass(mass_study):
    """Fig. 31: d grows with mu; about 92 % at A = 0.09 m, mu = 0.3."""
    for amplitude, d in mass_study[mass_study.amplitude >= 0.02].groupby("amplitude"):
        d = d.sort_values("grain_mass")
        assert d.efficiency_pct.iloc[-1] > d.efficiency_pct.iloc[0] + 3, amplitude
        assert (np.diff(d.efficiency_pct) > -2.5).all(), amplitude  # non-decreasing up to the noise
    best = mass_study[np.isclose(mass_study.amplitude, 0.09) & np.isclose(mass_study.grain_mass, 0.3)]
    assert best.efficiency_pct.iloc[0] >= 88
