"""The documentation's code runs: every ``bash`` and ``python`` block of the tutorial and the
how-to pages (marker ``docs``: ``make docs`` runs them after building the site, and CI runs
``make docs``), in order, in an empty folder of its own per page, at small size (each sweep gets
``SMALL`` unless the block says otherwise with ``<!-- small: k=v ... -->``). A block that cannot
run here says why in a ``<!-- not run: ... -->`` comment just above it. And the README stays
a README: at most 150 lines, nothing linked outside the repository."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [DOCS / "tutorial.md", *sorted((DOCS / "howto").glob("*.md"))]
SMALL = ["sim.duration=2.0", "pca.cm_duration=2.0", "control.duration=3.0", "control.compute_delay=0.02"]
BLOCK = re.compile(r"(?:<!-- (not run|small): ?(.*?) -->\n)?```(bash|python)\n(.*?)```", re.S)
SWEEP = re.compile(r"^(\s*)(python -m pipelines\.sweep|atpid-sweep)\b(.*)$")


def blocks(page: Path) -> list[tuple[str, str, str, str]]:
    """(kind, code, marker, its text) of each block of a page, in order."""
    return [(kind, code, marker or "", note) for marker, note, kind, code in BLOCK.findall(page.read_text())]


def small(line: str, overrides: list[str]) -> str:
    """A sweep's command line with the small overrides whose keys it does not set itself, put
    right after the command (before ``-m``, where Hydra's parser takes overrides)."""
    match = SWEEP.match(line)
    if not match:
        return line
    given = {w.split("=", 1)[0].lstrip("+~'") for w in match.group(3).split()}
    extra = [o for o in overrides if o.split("=", 1)[0] not in given]
    return f"{match.group(1)}{match.group(2)} {' '.join(extra)}{match.group(3)}"


@pytest.mark.docs
@pytest.mark.parametrize("page", PAGES, ids=[p.stem for p in PAGES])
def test_every_block_of_the_page_runs(page, tmp_path):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}", "HYDRA_FULL_ERROR": "0"}
    ran = 0
    for kind, code, marker, note in blocks(page):
        if marker == "not run":
            assert note.strip(), f"{page.name}: a block not run must say why"
            continue
        overrides = note.split() if marker == "small" else SMALL
        if kind == "bash":
            script = "\n".join(small(line, overrides) for line in code.splitlines())
            command = ["bash", "-euo", "pipefail", "-c", script]
        else:
            command = [sys.executable, "-c", code]
        result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, f"{page.name}:\n{code}\n--- stdout\n{result.stdout}\n--- stderr\n{result.stderr}"
        ran += 1
    assert ran, f"{page.name} has no block that runs"


def test_the_small_overrides_leave_what_a_command_sets():
    line = 'python -m pipelines.sweep grain_mass=1.5 sim.duration=9 -m || echo "exit $?"'
    assert small(line, SMALL) == (
        "python -m pipelines.sweep pca.cm_duration=2.0 control.duration=3.0 control.compute_delay=0.02 "
        'grain_mass=1.5 sim.duration=9 -m || echo "exit $?"'
    )


def test_the_readme_is_short_and_links_only_inside_the_repository():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert links and not [link for link in links if "://" in link or link.startswith("..")]
    for link in links:
        assert (ROOT / link.split("#")[0]).exists(), link


def test_the_docs_link_nowhere_outside_the_repository():
    for page in DOCS.rglob("*.md"):
        assert "://" not in re.sub(r"rerun\+http://\S+|http://127\.0\.0\.1\S*", "", page.read_text()), page
