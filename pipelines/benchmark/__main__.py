"""``python -m pipelines.benchmark``: every section, or those named with ``--only``."""

from __future__ import annotations

import argparse

from pipelines.benchmark import (  # noqa: F401 (each section module registers its section)
    REPORT,
    SECTIONS,
    checking,
    closed_loop,
    compile,
    contact,
    integrator,
    lifecycle,
    maps,
    pca,
    predictor,
    scale,
    search,
    workers,
    write_section,
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated of: {', '.join(SECTIONS)}")
    parser.add_argument("--repeats", type=int, default=15, help="timed repeats of the fast runs")
    parser.add_argument("--quick", action="store_true", help="skip the slowest baselines")
    parser.add_argument("--no-write", action="store_true", help="print only, leave reports/benchmark.md")
    args = parser.parse_args(argv)
    for name in args.only.split(","):
        if name not in SECTIONS:
            parser.error(f"--only: unknown section {name!r}; choose from {', '.join(SECTIONS)}")
        body = SECTIONS[name](args)
        print(body)
        if not args.no_write:
            write_section(name, body)
    if not args.no_write:
        print(f"written to {REPORT}")


if __name__ == "__main__":
    main()
