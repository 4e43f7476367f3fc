"""How the report's figures look and are written: the output format, the loop-outcome
markers, the axes' scales."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from atpid.decision.pca import LoopOutcome

# How figures are written: ``--format`` (png, pdf, svg) and ``--dpi`` (raster output).
OUTPUT = {"format": "png", "dpi": 130}
FORMATS = ("png", "pdf", "svg")
matplotlib.rcParams["svg.fonttype"] = "none"  # vector output keeps text as text
matplotlib.rcParams["pdf.fonttype"] = 42  # TrueType in PDF: text stays selectable and searchable

AXIS_LABEL = {"amplitude": "A (m)", "grain_mass": "μ", "gravity": "g (m/s²)"}


def save(fig, out: Path, name: str, written: list[Path], layout: bool = True) -> None:
    """Write ``fig`` as ``out/name.<format>`` (legends outside the axes kept) and close it."""
    if layout:
        fig.tight_layout()
    path = out / f"{name}.{OUTPUT['format']}"
    legends = [a for ax in fig.axes for a in ax.get_children() if isinstance(a, matplotlib.legend.Legend)]
    legends += fig.get_default_bbox_extra_artists()  # an explicit list replaces the default one
    fig.savefig(path, dpi=OUTPUT["dpi"], bbox_inches="tight", bbox_extra_artists=legends)
    plt.close(fig)
    written.append(path)


def series_label(grain_mass: float, gravity: float, vary_g: bool) -> str:
    label = f"μ = {grain_mass:g}"
    return label + (f", g = {gravity:g} m/s²" if vary_g else "")


# The loop outcome in the marker: filled where the criteria were met, open otherwise.
OUTCOME_MARKER = {
    outcome.value: marker
    for outcome, marker in {
        LoopOutcome.CRITERIA_MET: ("o", True),
        LoopOutcome.FIXED_POINT: ("s", False),
        LoopOutcome.ITERATION_LIMIT: ("^", False),
        LoopOutcome.NO_CYCLE_END: ("v", False),
        LoopOutcome.CLAMPED_CLOSED: ("D", False),
        LoopOutcome.RUN_FAILED: ("x", False),
        LoopOutcome.LEARNED: ("P", False),
    }.items()
}


def outcome_points(ax, x, y, outcomes, colour) -> None:
    """Markers by loop outcome over a line already drawn."""
    for outcome, (marker, filled) in OUTCOME_MARKER.items():
        sel = np.asarray(outcomes) == outcome
        if sel.any():
            ax.scatter(
                np.asarray(x)[sel],
                np.asarray(y)[sel],
                marker=marker,
                s=30,
                facecolors=colour if filled else "white",
                edgecolors=colour,
                zorder=3,
            )


def outcome_legend(ax, present, **where) -> None:
    """A second legend for the markers, beside the series legend already on ``ax``."""
    series = ax.get_legend()
    handles = [
        plt.Line2D([], [], ls="", marker=m, markerfacecolor="0.3" if f else "white", markeredgecolor="0.3", label=o)
        for o, (m, f) in OUTCOME_MARKER.items()
        if o in set(present)
    ]
    ax.legend(handles=handles, title="loop outcome", fontsize=7, title_fontsize=7, **(where or {"loc": "lower right"}))
    if series is not None:
        ax.add_artist(series)


def log_if_wide(ax, values, axis: str = "y") -> None:
    """A log axis only where the values span more than a decade."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values) & (values > 0)]
    if len(values) and values.max() > 10 * values.min():
        (ax.set_yscale if axis == "y" else ax.set_xscale)("log")
