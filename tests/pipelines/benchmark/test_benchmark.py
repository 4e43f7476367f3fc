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
    ):
        assert name in SECTIONS and name in shown


def test_an_unknown_section_is_refused_naming_the_choices(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--only", "nope", "--no-write"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--only: unknown section 'nope'" in err and "integrator" in err
