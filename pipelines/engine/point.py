"""One point of a sweep, as its planner made it and its worker runs it (light to import: a
worker process unpickles these without Hydra)."""

from __future__ import annotations

from dataclasses import dataclass, field

from atpid.model.plant import Plant
from atpid.operating_point import OperatingPoint


@dataclass(frozen=True)
class PlannedPoint:
    """One point of a sweep, as its planner made it: the words of this project keep "point" for
    the operating point itself (``atpid.OperatingPoint``, ``spec`` here), "key" for its hash
    (the tables' ``point`` column) and "planned point" for this, the unit of work of a sweep.

    key : hash of its resolved config: the resume key and the ``point`` column of every table.
    job : its name, from its overrides (bounded), as the ``job`` column and its recording's name.
    overrides : the overrides that made it.
    config : its resolved job config as plain data.
    parameters : the columns a row of it has (for a failed row if its job leaves none).
    spec : the validated operating point its worker runs (as it is: validated once, here).
    plant : the plant its validation built, which the worker runs.
    """

    key: str
    job: str
    overrides: tuple[str, ...]
    config: dict = field(repr=False)
    parameters: dict = field(repr=False)
    spec: OperatingPoint = field(repr=False)
    plant: Plant = field(repr=False)
