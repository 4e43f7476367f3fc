"""Figures and a summary from sweep tables.

    python -m pipelines.report data/sweeps/NAME                 # -> reports/NAME/
    python -m pipelines.report data/sweeps/A data/sweeps/B --out reports/paper

Each figure is drawn when its axes vary in the data, from the sweeps that feed it: a sweep's
config says which in ``figures`` (an experiment's YAML sets it; see ``pipelines.engine.config``).
``summary.md`` holds the tables and the paper's numbers beside ours (``reference.json`` the
same as data). The modules: ``load`` (tables, traces, tags), ``style`` (output and markers),
``studies`` and ``closed_loops`` (the figures), ``tables``, and ``reference`` (the paper's
numbers and figures, as data).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipelines.engine.exits import BadArgument, counted, guarded
from pipelines.report.closed_loops import closed_loop_figures, controller_figure, response_figure
from pipelines.report.design_map import design_map_figures
from pipelines.report.load import DECIDING, load, paper_mode, tagged, trace
from pipelines.report.reference import PAPER_FIGURE, PAPER_NUMBERS
from pipelines.report.studies import PAPER_MODE_SUFFIX, schedule_figures, sensitivity_figures, tuning_figure
from pipelines.report.style import FORMATS, OUTPUT
from pipelines.report.tables import ROOT, reference_table, reference_values, summary

__all__ = [
    "PAPER_FIGURE",
    "PAPER_NUMBERS",
    "closed_loop_figures",
    "controller_figure",
    "load",
    "main",
    "reference_table",
    "reference_values",
    "response_figure",
    "trace",
]


DPI = (30, 1200)  # a png's resolution: below, FreeType cannot draw text; above, one figure takes GBs


@guarded
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dirs", nargs="+", type=Path, help="sweep folders (or results.parquet files)")
    parser.add_argument("--out", type=Path, help="output folder (default reports/<first sweep's name>)")
    parser.add_argument(
        "--format", choices=FORMATS, default="png", help="figure format (pdf, svg: vector, text as text)"
    )
    parser.add_argument("--dpi", type=int, default=130, help=f"resolution of png figures, {DPI[0]} to {DPI[1]}")
    args = parser.parse_args(argv)
    if not DPI[0] <= args.dpi <= DPI[1]:
        raise BadArgument(f"--dpi={args.dpi}: must be in [{DPI[0]}, {DPI[1]}] dots per inch")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise BadArgument(f"--out={str(args.out)!r}: a file; the report needs a folder")
    OUTPUT.update(format=args.format, dpi=args.dpi)
    data = load(args.sweep_dirs)
    out = args.out or ROOT / "reports" / data.sweep.iloc[0]
    out.mkdir(parents=True, exist_ok=True)
    studies = tagged(data, "sensitivity")
    model = studies.control_mode.isin(DECIDING)
    written = sensitivity_figures(studies[model & ~paper_mode(studies)], out)
    reproduced = studies[model & paper_mode(studies)]
    if reproduced.amplitude.nunique() > 3:  # a sensitivity study run in paper mode too: its figures beside
        written += sensitivity_figures(reproduced, out, PAPER_MODE_SUFFIX)
    tuning_figure(data, out, written)
    schedule_figures(data, out, written)
    closed_loop_figures(data, out, written)
    design_map_figures(data, out, written)
    # figures of single runs, made beforehand by pipelines.studies.motion_figures and pipelines.studies.impact_phase
    singles = [*out.glob("*.png"), *out.glob(f"*.{args.format}")]
    written += sorted({p for p in singles if p.stem in PAPER_FIGURE and p not in written})
    path = summary(data, written, out)
    print(f"{counted(len(written), 'figure')} and {path} written to {out}")
