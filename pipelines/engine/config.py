"""Structured-config schema of ``conf/`` and its translation into atpid objects.

The schema classes are derived from atpid's own settings dataclasses (one source of truth for
names, types and defaults); OmegaConf then rejects unknown keys and wrong types at composition,
and ``checked_point`` runs atpid's range checks, so a bad value fails before any simulation.
"""

from __future__ import annotations

import functools
import json
import typing
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields, make_dataclass

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

import atpid
from atpid.control.closed_loop import SensorSettings
from atpid.control.controllers import ControlSettings
from atpid.decision import objective, pca, search
from atpid.model import complex as complex_model
from atpid.model.plant import Plant
from atpid.operating_point import CHECKED_ALONE, SETTINGS, ControlMode, OperatingPoint, RecordSettings, RunSettings
from atpid.ranges import RANGES
from pipelines.engine.launchers import LAUNCHERS
from pipelines.engine.provenance import ByIdentity, section_text


def schema_of(name: str, *classes: type) -> type:
    """A mutable dataclass with the fields (types, defaults) of the given frozen ones."""
    specs = []
    for cls in classes:
        hints = typing.get_type_hints(cls)
        for f in fields(cls):
            default = (
                field(default_factory=f.default_factory)
                if f.default_factory is not MISSING
                else field(default=f.default)
            )
            specs.append((f.name, hints[f.name], default))
    return make_dataclass(name, specs)


PlantSchema = make_dataclass("PlantSchema", [(k, float, field(default=v)) for k, v in atpid.PAPER_DEFAULTS.items()])
SimSchema = schema_of("SimSchema", atpid.SolverSettings, RunSettings)
PCASchema = schema_of("PCASchema", atpid.PCASettings)
ObjectiveSchema = schema_of("ObjectiveSchema", atpid.ObjectiveSettings)
TuningSchema = schema_of("TuningSchema", atpid.TuningSettings)
ControlSchema = schema_of("ControlSchema", ControlSettings)
SensorSchema = schema_of("SensorSchema", SensorSettings)
RecordSchema = schema_of("RecordSchema", RecordSettings)


def _option(schema: type, settings) -> object:
    """A config group's option: the schema filled with a settings object's values."""
    return schema(**{f.name: getattr(settings, f.name) for f in fields(schema)})


# The config groups' options, from the settings dataclasses themselves (their defaults, and the
# paper's variants they declare): the one declaration of every default. conf/ holds what is
# data beyond them (the paper's cases, the experiments, Hydra's help and sweeper).
GROUPS: dict[str, dict[str, object]] = {
    "plant": {"paper": PlantSchema()},
    "sim": {"default": SimSchema()},
    "pca": {"paper": PCASchema()},
    "tuning": {"cliff": TuningSchema(), "paper": _option(TuningSchema, atpid.TuningSettings.paper())},
    "objective": {
        "robust": ObjectiveSchema(),
        "paper": _option(ObjectiveSchema, atpid.DecisionSettings.paper().objective),
    },
    "control": {"paper": ControlSchema()},
    "sensor": {"laser": SensorSchema()},
    "record": {"default": RecordSchema(), "rerun": RecordSchema(rerun=True)},
}

# same_code: skip points done with this config by this code; reuse_stale: by any code (marked
# stale in the table); never: recompute every point.
RESUME_POLICIES = ("same_code", "reuse_stale", "never")

# The figures a sweep feeds (``figures: [...]`` in an experiment's YAML; pipelines.report):
# sensitivity: Figs. 27-31 from its model-based rows; tuning: Fig. 24 (case 1's candidates);
# schedule: Figs. 25-26; stand_responses: Figs. 9-12; closed_loops: each closed loop's response;
# controllers: the controllers side by side; design_map: the designer's maps over (log A, mu) per
# g (beyond the paper); schedule_learned: the schedule in learned mode beside the PCA's (a table).
# A sweep feeds the tables whatever its figures.
FIGURES = (
    "sensitivity",
    "tuning",
    "schedule",
    "schedule_learned",
    "stand_responses",
    "closed_loops",
    "controllers",
    "design_map",
)
DEFAULT_FIGURES = ("sensitivity", "tuning", "closed_loops", "controllers")


@dataclass
class Config:
    amplitude: float = 0.02
    grain_mass: float = 0.1
    gravity: float = 9.81
    control_mode: str = "model"  # a str, not an enum: shell completion then offers valid input
    height: typing.Optional[float] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    frequency: typing.Optional[float] = None  # noqa: UP045
    name: str = "adhoc"
    resume: str = "same_code"
    figures: list[str] = field(default_factory=lambda: list(DEFAULT_FIGURES))
    plant: PlantSchema = field(default_factory=PlantSchema)
    sim: SimSchema = field(default_factory=SimSchema)
    pca: PCASchema = field(default_factory=PCASchema)
    objective: ObjectiveSchema = field(default_factory=ObjectiveSchema)
    tuning: TuningSchema = field(default_factory=TuningSchema)
    control: ControlSchema = field(default_factory=ControlSchema)
    sensor: SensorSchema = field(default_factory=SensorSchema)
    record: RecordSchema = field(default_factory=RecordSchema)


def register() -> None:
    store = ConfigStore.instance()
    store.store(name="config_schema", node=Config)
    for group, options in GROUPS.items():
        for name, node in options.items():
            store.store(group=group, name=name, node=node, provider="atpid")
    for name, launcher in LAUNCHERS.items():  # hydra/launcher=cores|local|slurm, typed
        store.store(group="hydra/launcher", name=name, node=launcher, provider="atpid")
    # --help's list of keys, made from the declarations (conf/hydra/help/atpid.yaml: ${atpid_keys:})
    if not OmegaConf.has_resolver("atpid_keys"):
        OmegaConf.register_new_resolver("atpid_keys", help_keys)


# The keys that are not numbers (the numbers' ranges are atpid.ranges.RANGES): what they take.
CHOICES = {
    "control_mode": " | ".join(m.value for m in ControlMode),
    "name": "the sweep's folder data/sweeps/<name>/ (one plain folder name)",
    "resume": " | ".join(RESUME_POLICIES) + " (re-running into a name)",
    "figures": "what the report draws from the sweep: " + ", ".join(FIGURES),
    "objective.measure": " | ".join(objective.MEASURES) + " (the measure that judges a height)",
    "pca.start": " | ".join(pca.STARTS) + " (the search starts from the loop, or the learned predictor)",
    "pca.predictor": "a predictor file for pca.start=learned (null: the shipped one; train_predictor writes one)",
    "tuning.method": " | ".join(search.METHODS) + " (the search after the loop)",
    "sim.method": " | ".join(complex_model.METHODS)
    + " (free flight in closed form between the contacts, or Dormand-Prince everywhere)",
    "sim.rest": "true: a grain resting on a wall moves with the container, its overlap slaved (false: integrated)",
    "control.schedule": "[[t s, A m], ...]: the excitation by time (empty: amplitude throughout)",
    "control.measured_delay": "true: delay each decision by its wall-clock time (not reproducible)",
    "record.rerun": "true: a rerun recording of each point",
    "record.mode": "file | live (stream to a viewer as well)",
    "record.connect_url": "the viewer to stream to in live mode (empty: spawn one)",
    "record.sweep_view": "true: the sweep's live view, sweep.rrd beside its table",
}


def help_keys() -> str:
    """Every key of the config with its default and its range or choices, one line each, from
    the declarations: ``RANGES`` for numbers, ``CHOICES`` for the rest."""

    lines = []

    def line(key: str, default) -> None:
        text = RANGES[key].meaning + "; " + RANGES[key].describe() if key in RANGES else CHOICES[key]
        shown = "<timestamp>" if key == "name" else ("null" if default is None else default)
        shown = "[" + ",".join(map(str, shown)) + "]" if isinstance(shown, list) else shown
        lines.append(f"  {key}={shown}".ljust(36) + " " + text)

    config = Config()
    for f in fields(Config):
        value = getattr(config, f.name)
        if hasattr(value, "__dataclass_fields__"):
            lines.append(f"  {f.name} (choose its options with {f.name}=OPTION, set a key with {f.name}.KEY=VALUE):")
            for g in fields(value):
                line(f"{f.name}.{g.name}", getattr(value, g.name))
        else:
            line(f.name, value)
    return "\n".join(lines)


@functools.lru_cache(maxsize=4096)
def _build_cached(cls, text: str):
    """The settings object of a section's text (parsed afresh: no object shares the config's lists)."""
    data = json.loads(text)
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in data.items() if k in names})


def _build(cls, section: Mapping):
    """The settings object of a config section, built once per distinct section (a sweep's
    points mostly share them: the very same dict where a point's values leave it alone)."""
    if cls not in _BUILT:
        _BUILT[cls] = ByIdentity(lambda s: _build_cached(cls, section_text(s)))
    return _BUILT[cls](section)


_BUILT: dict[type, ByIdentity] = {}  # settings class -> its objects by section
_MODES = frozenset(m.value for m in ControlMode)


@functools.cache
def _schema(schema: type) -> tuple[frozenset, dict[str, type]]:
    """A schema's keys, and the schemas of its sections."""
    known, hints = frozenset(f.name for f in fields(schema)), typing.get_type_hints(schema)
    sections = {
        k: t for k, t in hints.items() if k in known and isinstance(t, type) and hasattr(t, "__dataclass_fields__")
    }
    return known, sections


def _check_keys(cfg: Mapping, schema: type, prefix: str = "") -> None:
    """Reject keys the schema does not know (``+key=value`` adds them past OmegaConf); each
    section checked once per distinct section object."""
    known, sections = _schema(schema)
    unknown = cfg.keys() - known - ({"hydra"} if not prefix else set())  # hydra: while the sweeper composes
    if unknown:
        key = next(k for k in cfg if k in unknown)
        raise ValueError(f"{prefix}{key}: unknown key (known: {', '.join(sorted(known))})")
    for key, sub in sections.items():
        if key in cfg:
            name = f"{prefix}{key}."
            if name not in _CHECKED:
                _CHECKED[name] = ByIdentity(functools.partial(_check_keys, schema=sub, prefix=name))
            _CHECKED[name](cfg[key])


_CHECKED: dict[str, ByIdentity] = {}  # a section's dotted prefix -> its sections, their keys checked


def check_name(name: object) -> str:
    """``name=`` is one plain folder name: no separators, not '.' or '..', bounded, so that
    nothing a sweep writes lands outside ``data/sweeps/<name>/``."""
    text = str(name)
    bad = not text.strip() or text in (".", "..") or text.startswith("-") or len(text) > NAME_MAX
    if bad or any(c in text for c in "/\\\0"):
        raise ValueError(
            f"name={text!r}: must be one plain folder name (no '/', not '.' or '..', at most {NAME_MAX} characters)"
        )
    return text


NAME_MAX = 100  # characters of a sweep's name


# OperatingPoint's settings: its field -> (the config section it is built from, its class)
SECTIONS = {name: ("sim" if name == "run" else name, kind) for name, kind in SETTINGS.items()}
_BUILT_FROM = {  # a config section -> (field, class, its keys) of each setting built from it
    section: [(name, kind, [f.name for f in fields(kind)]) for name, (of, kind) in SECTIONS.items() if of == section]
    for section in {of for of, _ in SECTIONS.values()}
}


def checked_point(cfg: Mapping | DictConfig, validated: dict | None = None) -> tuple[OperatingPoint, Plant]:
    """The job's OperatingPoint from its resolved config and the plant its check built: the
    one validation a point gets (``OperatingPoint.validate``; ValueError names the key).

    ``validated`` (a sweep's planner holds one) keeps the plant of every distinct set of what
    ``validate`` reads (``_reads``): a point that differs from a checked one only in settings
    checked alone (``CHECKED_ALONE``: the sensor's seed) is not validated again; its own
    values are still checked, when its settings are built.
    """
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    _check_keys(cfg, Config)
    check_name(cfg["name"])
    if cfg["resume"] not in RESUME_POLICIES:
        raise ValueError(f"resume={cfg['resume']!r}: must be one of {', '.join(RESUME_POLICIES)}")
    unknown = [tag for tag in cfg["figures"] if tag not in FIGURES]
    if unknown:
        raise ValueError(f"figures={cfg['figures']!r}: {unknown[0]!r} is none of {', '.join(FIGURES)}")
    mode = cfg["control_mode"]
    if mode not in _MODES:
        raise ValueError(f"control_mode={mode!r}: must be one of {', '.join(m.value for m in ControlMode)}")
    point = OperatingPoint(
        amplitude=cfg["amplitude"],
        grain_mass=cfg["grain_mass"],
        gravity=cfg["gravity"],
        control_mode=ControlMode(mode),
        height=cfg["height"],
        frequency=cfg["frequency"],
        plant=dict(cfg["plant"]),
        **{name: _build(kind, cfg[section]) for name, (section, kind) in SECTIONS.items()},
    )
    if validated is None:
        return point, point.validate()
    memo = _reads(point)
    if memo not in validated:
        validated[memo] = (point, point.validate())  # the point held: the ids in its memo stay its own
    return point, validated[memo][1]


def derived_point(cfg: Mapping, checked: Mapping, point: OperatingPoint) -> OperatingPoint | None:
    """``cfg``'s OperatingPoint when it differs from ``checked``, whose point ``point`` is,
    only in keys checked alone (``CHECKED_ALONE``): ``point`` with those settings built anew
    (their own checks run), and no other check, as ``validate`` reads nothing of them. None
    when anything else differs (the sections compared by identity first: a sweep's points
    share the sections their values leave alone)."""
    if len(cfg) != len(checked):
        return None
    changed = []
    for k, v in cfg.items():
        if v is not checked.get(k):
            if k not in CHECKED_ALONE:
                return None  # at the first: a point of a product of physical axes pays little here
            changed.append(k)
    if not changed:
        return None
    derived = object.__new__(OperatingPoint)  # a copy (copy.copy's reduce costs more than the rest)
    derived.__dict__.update(point.__dict__)
    for section in changed:
        new, old, alone = cfg[section], checked[section], CHECKED_ALONE[section]
        if new.keys() != old.keys() or any(new[k] != old[k] for k in new if k not in alone):
            return None
        for name, kind, keys in _BUILT_FROM[section]:  # frozen: set as its __init__ would
            object.__setattr__(derived, name, kind(**{k: new[k] for k in keys if k in new}))
    return derived


def _reads(point: OperatingPoint) -> tuple:
    """What ``validate`` reads of a point, as a memo key: its values, its settings objects (one
    per distinct section, so their identities) and, of a section with keys checked alone, the
    other keys' values."""
    memo = []
    for name, read in _READS:
        value = getattr(point, name)
        memo.append(id(value) if read is None else read(value))
    return tuple(memo)


def _read_of(name: str, kind) -> Callable | None:
    """How ``_reads`` keys one field of OperatingPoint (None: by the object's identity)."""
    if name in CHECKED_ALONE:
        kept = [g.name for g in fields(kind) if g.name not in CHECKED_ALONE[name]]
        return lambda value: tuple(getattr(value, k) for k in kept)
    if name == "plant":
        return lambda value: tuple(sorted(value.items()))
    if isinstance(kind, type) and hasattr(kind, "__dataclass_fields__"):
        return None
    return lambda value: value


_READS = [(name, _read_of(name, kind)) for name, kind in typing.get_type_hints(OperatingPoint).items()]


def unread(point: OperatingPoint, *, single: bool) -> list[str]:
    """The settings that ``point``'s mode (or a single run) does not read, each said as a
    warning: a value given there is ignored, and the user should know it."""
    mode = point.mode
    said = []
    if point.height is not None and mode is not ControlMode.FIXED:
        said.append(f"height={point.height!r}: control_mode={mode.value} does not read it (only control_mode=fixed)")
    if point.record.rerun and mode is ControlMode.DECISION:
        said.append("record.rerun=true: control_mode=decision runs no trajectory to record; no recording is written")
    if point.pca.start == "learned" and not point.decides:
        said.append(f"pca.start=learned: control_mode={mode.value} makes no model-based decision to start")
    if point.pca.start == "learned" and point.decides and point.objective.measure == "paper":
        said.append(
            "pca.start=learned with objective.measure=paper: the predictor learned the robust measure's optima; "
            "the search then judges its start by the paper's measure"
        )
    if single and point.record.sweep_view:
        said.append("record.sweep_view=true: a single run has no sweep view (it is a sweep's, with -m)")
    if point.record.mode == "live" and not point.record.rerun and single:
        said.append("record.mode=live: record.rerun=false, so nothing is recorded or streamed")
    return said
