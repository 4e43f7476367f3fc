"""The report's reading of a sweep folder."""

import pandas as pd

from pipelines.engine import store
from pipelines.engine.provenance import source_hash
from pipelines.report.load import load


def test_a_folder_swept_again_by_new_code_is_reported_from_the_new_rows(tmp_path, capsys):
    """A change of the code that changes the points' keys (a new setting) leaves the old code's
    rows beside the new ones: the report takes this code's, and says how many it left out."""
    rows = pd.DataFrame(
        {
            "point": ["a", "b", "c"],
            "grain_mass": [0.1, 0.1, 0.2],
            "status": ["ok"] * 3,
            "source_hash": ["0123456789abcdef", source_hash(), source_hash()],
        }
    )
    folder = tmp_path / "sweep"
    folder.mkdir()
    store.write_table(rows, folder / store.MERGED, {})
    data = load([folder])
    assert list(data.point) == ["b", "c"]
    assert "1 rows of other code versions left out" in capsys.readouterr().err
