"""A sweep's points: the override grammar expanded, each point composed and validated.

Composing every point with Hydra from scratch costs ~0.1 s a point, more than most points'
physics. Points that differ only in plain ``key=value`` overrides share everything else, so a
sweep is composed once per distinct combination of its structural overrides (config-group
choices, ``+``/``++``/``~``) through Hydra's public ``ConfigLoader.load_sweep_config``; each
point then takes that resolved config with its own leaf values set. A leaf value is converted
and type-checked once per distinct value, on the composed config itself (the typed schema
rejects a wrong type as Hydra would). Where an interpolation could read a swept leaf (a
``${...}`` that names it, or a value that is one), that combination is composed point by point
with Hydra instead: the fast path is taken only where it gives Hydra's own config
(``tests/pipelines/engine/test_plan.py`` compares the two).
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import itertools
import logging
import math
import re
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path

from hydra import initialize_config_module
from hydra.core.config_loader import ConfigLoader
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import ChoiceSweep, Override, RangeSweep, ValueType
from hydra.errors import HydraException
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, OmegaConf, ValueNode
from omegaconf.errors import OmegaConfBaseException

from pipelines.engine.config import checked_point, derived_point, register, unread
from pipelines.engine.point import PlannedPoint
from pipelines.engine.provenance import UNKEYED, config_hash, key_of, key_texts
from pipelines.engine.text import one_line

log = logging.getLogger("atpid.sweep")

MAX_POINTS = 200_000  # a sweep larger than this is refused before anything is composed
JOB_NAME_MAX = 120  # characters of a point's name; longer ones are cut and given a hash
HEARTBEAT_S = 5.0
CHECKED_PER_S = 10_000  # points checked a second here (20,000 over seeds, 9,000 over A x mu: benchmark "checking")


class BadInput(ValueError):
    """Input that stops a sweep before any work: one line, exit code 2."""


def job_name(overrides: Sequence[str], exclude: Sequence[str]) -> str:
    """The point's name: its overrides, sorted (as Hydra names job folders), less the keys
    that do not identify it; cut and given a short hash when long, so it stays a file name."""
    keep = sorted(o for o in overrides if o.split("=", 1)[0].lstrip("+~") not in exclude)
    name = ",".join(keep).replace("/", "_") or "default"
    if len(name) > JOB_NAME_MAX:
        digest = hashlib.sha256(name.encode()).hexdigest()[:10]
        name = f"{name[: JOB_NAME_MAX - 12]}~{digest}"
    return name


def _float_range(value: RangeSweep) -> tuple[Decimal, Decimal, int]:
    """A floating range as typed, in decimal: its start, step and count (stop excluded).
    ``range(0.005,0.1,0.0025)`` is 0.005, 0.0075, ... 0.0975: 38 values, each as typed, where
    Hydra's binary accumulation names them 0.007500000000000001 and may add one at the stop."""
    start, stop, step = (Decimal(repr(float(x))) for x in (value.start, value.stop, value.step))
    if step == 0:
        raise BadInput("range(...): a step of 0 never ends")
    return start, step, max(0, math.ceil((stop - start) / step))


def _is_float_range(value) -> bool:
    return isinstance(value, RangeSweep) and not (
        isinstance(value.start, int) and isinstance(value.stop, int) and isinstance(value.step or 1, int)
    )


def _count(override: Override) -> int:
    if not override.is_sweep_override():
        return 1
    value = override.value()
    if _is_float_range(value):
        return _float_range(value)[2]
    if isinstance(value, RangeSweep):
        return len(range(int(value.start), int(value.stop), int(value.step or 1)))
    return sum(1 for _ in override.sweep_string_iterator())


def _values(override: Override) -> Iterator[str]:
    """A sweep override's values as text: a floating range's as typed (``_float_range``)."""
    value = override.value()
    if _is_float_range(value) and not value.shuffle:
        start, step, count = _float_range(value)
        return (repr(float(start + k * step)) for k in range(count))
    return override.sweep_string_iterator()


def expand(parsed: Sequence[Override], given: int) -> tuple[list[list[str]], int]:
    """Every point's overrides (the product of the sweeps, first key slowest) and the count,
    which is checked before anything is expanded. The first ``given`` overrides come from the
    sweeper's ``params`` (an experiment's); a later one of the same key (the command line)
    replaces it, and a key given twice on the command line is refused."""
    lists: dict[str, Override] = {}  # a later override of a key takes its place (Hydra's order)
    from_command_line: dict[str, Override] = {}
    for i, o in enumerate(parsed):
        key = o.key_or_group
        if i >= given:
            if key in from_command_line:
                first = from_command_line[key].input_line
                raise BadInput(f"{key}: given twice ({first} and {o.input_line}); give each key once")
            from_command_line[key] = o
        lists[key] = o
    overrides = list(lists.values())
    for o in overrides:
        if o.is_sweep_override() and not o.is_discrete_sweep():
            raise BadInput(f"{o.input_line}: an interval sweep has no points to enumerate; give a list or a range")
        if o.is_sweep_override() and o.is_hydra_override():
            raise BadInput(f"{o.input_line}: Hydra's own settings cannot be swept")
    count = math.prod(_count(o) for o in overrides)
    if count > MAX_POINTS:
        raise BadInput(f"the sweep has {count:,} points, more than {MAX_POINTS:,}; split it into several sweeps")
    if count == 0:
        raise BadInput("the sweep has no points (an empty range?)")
    choices = []
    for o in overrides:
        key = o.get_key_element()
        values = _values(o) if o.is_sweep_override() else [o.get_value_element_as_str()]
        choices.append([f"{key}={v}" for v in values])
    return choices, count


def element_overrides(parsed: Sequence[Override], choices: list[list[str]]) -> dict[str, Override]:
    """Each swept value's own override, made from its sweep's parse (``key=value`` text ->
    Override), so that no point's overrides go through the grammar again: Hydra's parser takes
    ~0.4 ms an override, more than the rest of a point's check."""
    made: dict[str, Override] = {}
    sweeps = {o.get_key_element(): o for o in parsed if o.is_sweep_override()}
    for texts in choices:
        key = texts[0].split("=", 1)[0]
        o = sweeps.get(key)
        if o is None:
            continue
        value = o.value()
        if isinstance(value, ChoiceSweep) and not value.shuffle:
            elements = value.list
        elif isinstance(value, RangeSweep) and not value.shuffle:
            elements = [float(t.split("=", 1)[1]) if _is_float_range(value) else int(t.split("=", 1)[1]) for t in texts]
        else:
            continue
        if len(elements) != len(texts) or any(isinstance(e, (ChoiceSweep, RangeSweep)) for e in elements):
            continue
        for text, element in zip(texts, elements, strict=True):
            made[text] = Override(
                type=o.type,
                key_or_group=o.key_or_group,
                value_type=ValueType.ELEMENT,
                _value=element,
                package=o.package,
                input_line=text,
                config_loader=o.config_loader,
            )
    return made


def _interpolations(node) -> Iterator[str]:
    if isinstance(node, dict):
        for value in node.values():
            yield from _interpolations(value)
    elif isinstance(node, list):
        for value in node:
            yield from _interpolations(value)
    elif isinstance(node, str) and "${" in node:
        yield node


def job_config(cfg: DictConfig) -> dict:
    """The job's resolved config as plain data, less Hydra's own node."""
    job = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    OmegaConf.copy_cache(from_config=cfg, to_config=job)  # the same ${now:...} as the sweep's
    return OmegaConf.to_container(job, resolve=True)


def _set(config: dict, key: str, value) -> dict:
    """A copy of ``config`` with ``key`` (dotted) set, sharing every untouched section."""
    head, _, rest = key.partition(".")
    out = dict(config)
    out[head] = _set(out[head], rest, value) if rest else value
    return out


@dataclass
class _Composition:
    """One structural combination: its composed config, resolved, and the leaf values seen."""

    cfg: DictConfig
    resolved: dict
    fast: bool
    values: dict = field(default_factory=dict)  # a leaf override's text -> its converted value
    nodes: dict = field(default_factory=dict)  # key -> its typed node (None: not a scalar node)
    last: tuple | None = None  # (the last point planned of it, its parameters, its key's texts)


class Planner:
    """Composes and validates every point of a sweep (see the module's docstring)."""

    def __init__(self, master: DictConfig, loader: ConfigLoader):
        self.master, self.loader = master, loader
        # resolved once here, so that every point's copy of the master's cache has the same
        # time stamp in its name (${now:...}), as Hydra's own jobs do
        self.name = str(master.name)
        self.dir = Path(str(master.hydra.sweep.dir))
        self.parser = OverridesParser.create(config_loader=loader)
        self.exclude = list(master.hydra.job.config.override_dirname.exclude_keys)
        self.compositions: dict[tuple, _Composition] = {}
        self.composed_by_hydra = 0
        self.parsed: dict[str, Override] = {}  # an override's text -> parsed, once
        self.groups: dict[str, bool] = {}  # a key -> whether it names a config group
        self.structural: dict[str, bool] = {}  # an override's text -> whether it changes the composition
        self.varying: set[str] = set()  # the keys that take more than one value
        self.validated: dict[tuple, tuple] = {}  # what validate reads -> (a point it read, its plant)

    def _parse(self, overrides: list[str]) -> list[Override]:
        new = [o for o in overrides if o not in self.parsed]
        if new:
            self.parsed.update(zip(new, self.parser.parse_overrides(new), strict=True))
        return [self.parsed[o] for o in overrides]

    def _structural(self, o: Override) -> bool:
        """A config-group choice, an addition or deletion: changes the composition, not a value
        (asked once per override)."""
        if o.input_line not in self.structural:
            key = o.key_or_group
            if key not in self.groups:
                self.groups[key] = bool(self.loader.get_group_options(key))
            changes = o.is_add() or o.is_delete() or o.is_force_add() or o.is_hydra_override() or o.package is not None
            self.structural[o.input_line] = changes or self.groups[key]
        return self.structural[o.input_line]

    def parse(self, params: Sequence[str], arguments: Sequence[str]) -> tuple[list[list[str]], int]:
        try:
            parsed = self.parser.parse_overrides([*params, *arguments])
        except HydraException as exc:
            raise BadInput(one_line(exc)) from None
        choices, count = expand(parsed, len(params))
        self.parsed.update(element_overrides(parsed, choices))
        return choices, count

    def points(self, params: Sequence[str], arguments: Sequence[str]) -> list[PlannedPoint]:
        """Every point, composed and checked; the first bad one stops it (``BadInput``)."""
        choices, count = self.parse(params, arguments)
        # a point is named by what varies in the sweep (the rest is the same for every point)
        self.varying = {c[0].split("=", 1)[0].lstrip("+~") for c in choices if len(c) > 1}
        start = last = time.perf_counter()
        if count > 20_000:
            log.info(f"checking {count:,} points (about {count / CHECKED_PER_S:.0f} s) ...")
        points, seen = [], {}
        collecting = gc.isenabled()
        gc.disable()  # what is made here lives on: the collector's passes over it cost a fifth
        try:
            for overrides in itertools.product(*choices):
                point = self.point(list(overrides))
                if point.key in seen:  # two spellings of one config (0.1 and 0.10): one point
                    continue
                seen[point.key] = point
                points.append(point)
                if time.perf_counter() - last > HEARTBEAT_S:
                    last = time.perf_counter()
                    log.info(f"checked {len(points):,} of {count:,} points")
        finally:
            if collecting:
                gc.enable()
        said: dict[str, None] = {}
        asked: set[tuple] = set()
        for p in points:  # each distinct warning once, asked once per distinct set of what it reads
            spec = p.spec
            reads = (spec.control_mode, spec.height, spec.record, spec.pca.start, spec.objective.measure)
            if reads not in asked:
                asked.add(reads)
                for warning in unread(spec, single=False):
                    said.setdefault(warning)
        for warning in said:
            log.warning(warning)
        elapsed = time.perf_counter() - start
        if count > 100:
            log.info(f"{count:,} points checked in {elapsed:.1f} s ({count / max(elapsed, 1e-9):,.0f}/s)")
        return points

    def point(self, overrides: list[str]) -> PlannedPoint:
        try:
            parsed = self._parse(overrides)
        except HydraException as exc:
            raise BadInput(f"{_where(overrides)}: {one_line(exc)}") from None
        leaves = [o for o in parsed if not self._structural(o)]
        structural = tuple(o.input_line for o in parsed if o not in leaves)
        signature = (structural, tuple(o.key_or_group for o in leaves))
        comp = self.compositions.get(signature)
        try:
            if comp is None:
                comp = self.compositions[signature] = self._compose(overrides, leaves)
            if comp.fast:
                config = comp.resolved
                for o in leaves:
                    config = _set(config, o.key_or_group, self._leaf(comp, o))
            else:
                self.composed_by_hydra += 1
                config = job_config(self.loader.load_sweep_config(self.master, overrides))
        except (HydraException, OmegaConfBaseException) as exc:
            raise BadInput(f"{_where(overrides)}: {one_line(exc)}") from None
        try:
            last = comp.last  # the last point planned of this composition
            point = derived_point(config, last[0].config, last[0].spec) if last is not None else None
            if point is None:
                point, plant = checked_point(config, self.validated)
                parameters = point.parameters(plant)
            else:  # its plant and parameters are the last point's: nothing it changed reads them
                plant, parameters = last[0].plant, last[1]
        except ValueError as exc:
            raise BadInput(f"{_where(overrides)}: {exc}") from None
        texts = key_texts(config, like=(last[0].config, last[2]) if last is not None else None)
        planned = PlannedPoint(
            key=key_of(texts),
            job=job_name([o for o in overrides if o.split("=", 1)[0].lstrip("+~") in self.varying], self.exclude),
            overrides=tuple(overrides),
            config=config,
            parameters={**swept_columns(config, overrides), **parameters},
            spec=point,
            plant=plant,
        )
        if comp.fast:
            comp.last = (planned, parameters, texts)
        return planned

    def _compose(self, overrides: list[str], leaves: list[Override]) -> _Composition:
        cfg = self.loader.load_sweep_config(self.master, overrides)
        unresolved = OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]))
        keys = [o.key_or_group for o in leaves]
        texts = list(_interpolations(unresolved))
        # an interpolation that may read a swept leaf, or a leaf value that is one: Hydra's path
        fast = not any("${" in o.get_value_element_as_str() for o in leaves) and not any(
            re.search(rf"(?<!\w){re.escape(key.split('.')[-1])}(?!\w)", text) for key in keys for text in texts
        )
        return _Composition(cfg, job_config(cfg), fast)

    def _leaf(self, comp: _Composition, o: Override):
        """The leaf's value as the typed config holds it (converted and checked once)."""
        if o.input_line not in comp.values:
            try:
                comp.values[o.input_line] = self._converted(comp, o)
            except (OmegaConfBaseException, OverflowError) as exc:  # OverflowError: past a float's range
                text = o.get_value_element_as_str()
                raise HydraException(f"{o.key_or_group}={text}: {one_line(exc)}") from None
        return comp.values[o.input_line]

    @staticmethod
    def _converted(comp: _Composition, o: Override):
        """A scalar leaf by its typed node's own conversion (what ``OmegaConf.update`` runs, at a
        tenth of its cost; the node found once per key); anything else by an update of the
        composed config."""
        key = o.key_or_group
        if key not in comp.nodes:
            parent, _, leaf = key.rpartition(".")
            section = OmegaConf.select(comp.cfg, parent) if parent else comp.cfg
            node = section._get_node(leaf, throw_on_missing_key=False) if isinstance(section, DictConfig) else None
            comp.nodes[key] = node if isinstance(node, ValueNode) else None
        node, value = comp.nodes[key], o.value()
        if node is not None and not isinstance(value, (str, list, dict)) and value is not None:
            return node.validate_and_convert(value)
        OmegaConf.update(comp.cfg, key, value, merge=True)
        value = OmegaConf.select(comp.cfg, key)
        if isinstance(value, (DictConfig, ListConfig)):
            value = OmegaConf.to_container(value, resolve=True)
        return value


def _where(overrides: Sequence[str]) -> str:
    return f"invalid sweep point [{' '.join(overrides)}]"


def single_point(cfg: DictConfig, overrides: Sequence[str], exclude: Sequence[str]) -> PlannedPoint:
    """The one point of a single run (no ``-m``), from Hydra's composed config (its ``hydra``
    node left out)."""
    config = job_config(cfg)
    point, plant = checked_point(config)
    return PlannedPoint(
        key=config_hash(config),
        job=job_name(list(overrides), exclude),
        overrides=tuple(overrides),
        config=config,
        parameters={**swept_columns(config, list(overrides)), **point.parameters(plant)},
        spec=point,
        plant=plant,
    )


def select(config: Mapping, key: str, default=None):
    """``OmegaConf.select`` on plain data: the value at a dotted key, or ``default``."""
    node = config
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:  # plain data
            return default
        node = node[part]
    return node


def swept_columns(config: Mapping, overrides: Sequence[str]) -> dict[str, object]:
    """The point's overrides as columns, typed by the config (``sensor.noise_std`` -> 0.002);
    a group choice (``+case=case_1``) or a list as typed."""
    columns = {}
    for item in overrides:
        key, _, text = item.partition("=")
        key = key.lstrip("+~")
        if key in UNKEYED or key == "experiment" or key.startswith("hydra"):
            continue
        value = select(config, key, default=text)
        columns[key] = text if isinstance(value, (dict, list)) else value
    return columns


@contextlib.contextmanager
def multirun_config(overrides: Sequence[str]) -> Iterator[tuple[DictConfig, ConfigLoader, list[str], list[str]]]:
    """Hydra's sweep config for ``overrides`` (as with ``-m``), its config loader, the sweeper's
    ``params`` and the task's overrides, for Python callers; Hydra's global state is set up
    while the context lasts (so it is not entered inside another ``hydra.initialize``)."""

    register()
    with initialize_config_module("pipelines.conf", version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        master = loader.load_configuration("config", list(overrides), run_mode=RunMode.MULTIRUN)
        params = [f"{k}={v}" for k, v in (master.hydra.sweeper.params or {}).items()]
        yield master, loader, params, list(master.hydra.overrides.task)


def compose_points(overrides: Sequence[str]) -> list[PlannedPoint]:
    """Every point of the sweep that ``overrides`` (with ``-m``) would run, composed through
    Hydra as the sweeper does (for Python callers: benchmarks, studies)."""
    with multirun_config(overrides) as (master, loader, params, task):
        return Planner(master, loader).points(params, task)
