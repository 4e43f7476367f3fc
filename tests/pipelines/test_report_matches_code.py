"""The committed paper report is what the code gives: its headline numbers, recomputed."""

import pytest

from pipelines.report import load, reference_table

from .conftest import ROOT, run_sweep

COMMITTED = ROOT / "reports" / "paper" / "summary.md"


def reference_rows(text: str) -> dict[str, str]:
    """quantity -> atpid's value, from a report's table of the paper's numbers."""
    section = text.split("## The paper's numbers beside ours", 1)[1].split("\n## ", 1)[0]
    rows = [line.strip("|").split("|") for line in section.splitlines() if line.startswith("| ")]
    return {cells[0].strip(): cells[2].strip() for cells in rows[1:] if len(cells) == 3}


def recomputed(tmp_path, sweeps: dict[str, list[str]]) -> dict[str, str]:
    """The report's table of the paper's numbers for fresh sweeps (folders named as the report expects)."""
    for name, args in sweeps.items():
        proc = run_sweep(*args, f"name={name}", "-m", timeout=1200, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-3000:]
    data = load([tmp_path / "data" / "sweeps" / name for name in sweeps])
    return reference_rows("## The paper's numbers beside ours\n" + reference_table(data) + "\n## end")


def assert_committed(fresh: dict[str, str], expected_rows: int) -> None:
    committed = reference_rows(COMMITTED.read_text())
    assert len(fresh) >= expected_rows
    for quantity, value in fresh.items():
        assert committed.get(quantity) == value, f"reports/paper/summary.md is stale at {quantity!r}: make paper"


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
