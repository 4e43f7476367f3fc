"""The command line's overrides, checked where Hydra would refuse them in several lines: a
grammar error named, a key given twice, Hydra's output folders, a deletion, a sweep without
``-m``; and Hydra's refusals of a composition (an unknown key, a wrong type) said in one line
that keeps Hydra's reason (``hydra_reason``).
"""

from __future__ import annotations

import difflib
import functools
import importlib.resources
import sys

from hydra import compose, initialize_config_module
from hydra.core.config_store import ConfigStore
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import OmegaConf

from pipelines.engine.config import check_name
from pipelines.engine.text import one_line

# Hydra's keys that would move what a sweep writes out of data/sweeps/<name>/ (or data/runs/<name>/)
OUTPUT_KEYS = ("hydra.sweep.", "hydra.run.", "hydra.output_subdir", "hydra.runtime.", "hydra.job.chdir")


def check_arguments(argv: list[str]) -> str | None:
    """One line for command-line input that Hydra would refuse in several lines, or take
    against the user's meaning; None when the overrides may go to Hydra (and for arguments
    that ask Hydra for something else: --help, --cfg, completion). Parsed only: Hydra composes
    the config once, after this, and its refusals are said by ``hydra_reason``."""
    if any(a.startswith("-") and a not in ("-m", "--multirun") for a in argv):
        return None
    multirun = any(a in ("-m", "--multirun") for a in argv)
    overrides = [a for a in argv if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException:
        return grammar_error(overrides)
    seen: dict[str, str] = {}
    for o in parsed:
        key = o.key_or_group
        if key in seen:
            return f"{key}: given twice ({seen[key]} and {o.input_line}); give each key once"
        seen[key] = o.input_line
        if key.startswith(OUTPUT_KEYS):
            return (
                f"{o.input_line}: Hydra's output folders are atpid's to choose (data/sweeps/<name>/, "
                "data/runs/<name>/ under the current folder); set name= instead"
            )
        if key == "experiment" and o.is_sweep_override():
            return (
                f"{o.input_line}: each experiment is a sweep of its own, with its own points and name; "
                "run them one at a time (+experiment=NAME -m)"
            )
        if o.is_delete() and not o.is_hydra_override() and not is_group(key):
            return f"{o.input_line}: atpid reads every key of its config; give {key}=VALUE instead of deleting it"
        if o.is_sweep_override() and not multirun:
            return f"{o.input_line}: a sweep over {key} needs -m (--multirun)"
        if key == "name" and not o.is_sweep_override():
            try:
                check_name(o.value())  # before Hydra creates any folder
            except ValueError as exc:
                return str(exc)
    return None


def grammar_error(arguments: list[str]) -> str:
    """The first override that Hydra's grammar refuses, named, with Hydra's reason."""
    parser = OverridesParser.create()
    for argument in arguments:
        try:
            parser.parse_overrides([argument])
        except HydraException as exc:
            reason = one_line(exc).split(" See https://")[0]
            return f"{argument}: not in Hydra's override grammar ({reason})"
    return "the overrides are not in Hydra's override grammar"


@functools.cache
def _known_keys() -> tuple[str, ...]:
    """Every dotted key of the composed default config, Hydra's own included."""
    with initialize_config_module("pipelines.conf", version_base="1.3"):
        cfg = compose("config", return_hydra_config=True)
    keys: list[str] = []

    def walk(node, prefix):
        for k, v in node.items():
            key = f"{prefix}{k}"
            keys.append(key)
            if isinstance(v, dict):
                walk(v, f"{key}.")

    walk(OmegaConf.to_container(cfg, resolve=False), "")
    return tuple(keys)


def is_group(key: str) -> bool:
    """Whether ``key`` names one of atpid's config groups: a folder of ``conf/`` (``case``,
    ``experiment``) or a group of Hydra's ConfigStore (``plant``, ``tuning``, ``hydra/launcher``:
    ``pipelines.engine.config.register``)."""
    name = key.lstrip("+~")
    if importlib.resources.files("pipelines.conf").joinpath(name).is_dir():
        return True
    try:
        return isinstance(ConfigStore.instance().list(name), list)
    except OSError:  # ConfigStore's "not found"
        return False


def unknown_key(key: str) -> str:
    """'plant.stifness: no such key (did you mean plant.stiffness?); plant has: ...'."""
    known = _known_keys()
    parent = key.rpartition(".")[0]
    depth = key.count(".")
    near = difflib.get_close_matches(key, [k for k in known if k.count(".") == depth], n=3, cutoff=0.6)
    # the section's own keys (Hydra's only where the key is Hydra's)
    hydra = parent.startswith("hydra")
    siblings = sorted(k for k in known if k.rpartition(".")[0] == parent and (hydra or not k.startswith("hydra.")))
    hint = f" (did you mean {' or '.join(near)}?)" if near else ""
    where = f"{parent} has" if parent else "the top level has"
    listed = ", ".join(k.rpartition(".")[2] for k in siblings[:40])
    return f"{key}: no such key{hint}; {where}: {listed} (python -m pipelines.sweep --help lists every key)"


def hydra_reason(exc: BaseException) -> str:
    """Hydra's refusal of a composition as one line that keeps its reason: the override and
    the conversion that failed, or for an unknown key the near matches and its section's keys."""
    cause = exc.__cause__ or exc.__context__
    text = str(exc)
    if text.startswith("Could not override '") or text.startswith("Could not append to config."):
        key = text.split("'")[1] if "'" in text else ""
        if key:
            return unknown_key(key)
    if cause is not None and text.startswith("Error merging override"):
        given = text.removeprefix("Error merging override").strip()
        reason = str(cause).splitlines()[0].strip()
        if "converted to Integer" in reason:
            reason += " (needs an integer)"
        return f"{given}: {reason}"
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    keep = [line for line in lines if not line.startswith(("full_key:", "object_type=", "reference_type="))]
    reason = " ".join(keep).split(" Config search path:")[0] or type(exc).__name__
    key = next((line.removeprefix("full_key:").strip() for line in lines if line.startswith("full_key:")), "")
    if isinstance(exc, OverflowError):  # a number past a float's range, met converting it
        reason += f" (above {sys.float_info.max:.3g})"
    return f"{key}: {reason}" if key and key not in reason else reason
