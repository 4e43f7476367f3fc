"""The committed paper report is what the code gives: its headline numbers, recomputed, and
where atpid claims to reproduce the paper's number, within the claimed tolerance."""

import json

import pytest

from pipelines.report import load
from pipelines.report.reference import PAPER_NUMBERS
from pipelines.report.tables import REFERENCE, Ours, reference_values
from tests.pipelines.conftest import ROOT, run_sweep

COMMITTED = ROOT / "reports" / "paper" / REFERENCE


def recomputed(tmp_path, sweeps: dict[str, list[str]]) -> dict[str, Ours]:
    """atpid's side of the reference table for fresh sweeps."""
    for name, args in sweeps.items():
        proc = run_sweep(*args, f"name={name}", "-m", timeout=1200, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-3000:]
    return reference_values(load([tmp_path / "data" / "sweeps" / name for name in sweeps]))


def assert_committed(fresh: dict[str, Ours], expected_rows: int) -> None:
    committed = json.loads(COMMITTED.read_text())
    assert len(fresh) >= expected_rows
    for key, ours in fresh.items():
        assert committed[key]["paper"] == PAPER_NUMBERS[key].paper
        assert committed[key]["atpid"] == ours.text, f"reports/paper is stale at {key!r}: make paper"
        claim = PAPER_NUMBERS[key]
        if claim.tolerance is not None:  # the README's claims of agreement with the paper
            assert ours.value == pytest.approx(claim.value, rel=claim.tolerance), key


def test_case_1_headline_of_the_committed_report(tmp_path):
    """Case 1 (A = 0.02 m, mu = 0.1): A_pred, h_pred, X_ud, h_PCA, h_opt and d, to the digit."""
    assert_committed(recomputed(tmp_path, {"case_1": ["+case=case_1"]}), expected_rows=5)


@pytest.mark.slow
def test_every_headline_of_the_committed_report(tmp_path):
    """Cases 1-3 in both readings and in paper mode, A = 0.09 m with mu = 0.3, the stand cases,
    the schedule."""
    studies = ("paper_cases", "paper_mode", "measured_cases", "schedule")
    fresh = recomputed(tmp_path, {name: [f"+experiment={name}"] for name in studies})
    assert_committed(fresh, expected_rows=16)


def test_every_reference_row_is_the_papers():
    """The committed table holds only the paper's numbers, as the reference data states them."""
    committed = json.loads(COMMITTED.read_text())
    assert committed and set(committed) <= set(PAPER_NUMBERS)
    for key, row in committed.items():
        assert (row["quantity"], row["paper"]) == (PAPER_NUMBERS[key].quantity, PAPER_NUMBERS[key].paper)
