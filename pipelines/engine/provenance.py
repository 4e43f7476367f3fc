"""What a row says of where it came from: the point's key (``config_hash``), the code that
computed it (``source_hash``, ``code_revision``) and the installed version.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import math
import subprocess
from pathlib import Path

from omegaconf import OmegaConf

from atpid.learned.predictor import file_digest, shipped_digest


@functools.cache
def code_revision() -> str:
    """The git revision of the code that ran (with '-dirty' for uncommitted changes); asked once
    per process."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


# The code that computes a row: the library, and the engine's modules that plan, compute, key
# and store it (the command line, the launchers, the report, the benchmarks and the tools only
# hand points on or read rows).
ROW_SOURCES = (
    "atpid",
    *(
        f"pipelines.engine.{name}"
        for name in ("config", "plan", "point", "worker", "store", "schema", "provenance", "warmup")
    ),
)


@functools.cache
def package_version() -> str:
    """The installed atpid's version (its metadata), 'unknown' when it runs uninstalled."""
    try:
        return importlib.metadata.version("atpid")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


@functools.cache
def source_hash() -> str:
    """Hash of the Python sources that compute a row (``ROW_SOURCES``), read from the files
    that this process imports: an uncommitted edit changes it as a commit does, and an
    installed package has one without git."""
    digest = hashlib.sha256()
    for name in ROW_SOURCES:
        origin = Path(importlib.util.find_spec(name).origin)
        files = sorted(origin.parent.rglob("*.py")) if origin.name == "__init__.py" else [origin]
        for path in files:
            digest.update(f"{name}/{path.relative_to(origin.parent)}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


# How a point is watched, not what it computes nor what its recording holds: no part of its key.
RECORD_UNKEYED = ("mode", "sweep_view", "connect_url")
# overrides that change no result (nor the point's key, nor its columns)
UNKEYED = ("name", "resume", "figures", *(f"record.{k}" for k in RECORD_UNKEYED))


def config_hash(config) -> str:
    """Hash of the resolved job config (plain data or a DictConfig), less what does not change
    the result: the point's key. It is the SHA-256 of ``dumps`` of that config."""
    if not isinstance(config, dict):
        config = OmegaConf.to_container(config, resolve=True)
    return key_of(key_texts(config))


def key_texts(config: dict, like: tuple[dict, dict] | None = None) -> dict[str, str]:
    """The texts of the config's keyed parts (``dumps`` of each top-level value less its
    unkeyed keys), each made once per distinct section; ``like`` is another point's config
    and texts, whose texts stand for the sections this one shares with it."""
    seen, said = like if like is not None else ({}, {})
    if like is not None and config.keys() == seen.keys():  # a point of the same composition
        texts = dict(said)
        for k, v in config.items():
            if v is not seen[k] and k not in _UNKEYED_TOP:
                texts[k] = section_text(v, _DROPPED.get(k, ()))
    else:
        texts = {k: section_text(v, _DROPPED.get(k, ())) for k, v in config.items() if k not in _UNKEYED_TOP}
    pca = config.get("pca", {})
    if pca.get("start") == "learned":  # the predictor's file decides too
        if pca is seen.get("pca") and "predictor" in said:
            texts["predictor"] = said["predictor"]
        else:
            path = pca.get("predictor")
            texts["predictor"] = dumps(shipped_digest() if path is None else file_digest(path))
    else:
        texts.pop("predictor", None)
    return texts


def key_of(texts: dict[str, str]) -> str:
    """The point's key from its config's texts: the hash of their ``dumps``, as made."""
    return hashlib.sha256(_object_text(texts).encode()).hexdigest()[:16]


def _object_text(texts: dict[str, str]) -> str:
    """``dumps`` of a dict from its values' texts: the keys sorted, as ``json.dumps`` writes them."""
    return "{" + ", ".join([f"{_scalar_text(str, k)}: {texts[k]}" for k in sorted(texts)]) + "}"


_UNKEYED_TOP = frozenset({"hydra", *(k for k in UNKEYED if "." not in k)})
# keys of a section that do not key a point: how it is watched, and the predictor's path (the
# file's contents key the point)
_DROPPED = {"record": RECORD_UNKEYED, "pca": ("predictor",)}


def dumps(data) -> str:
    return json.dumps(data, sort_keys=True, default=str)


class ByIdentity:
    """A memo keyed by an object's identity: a sweep's points share every config section that
    their values leave alone, the very same dict. Each object is held beside its value, so its
    id is not reused while the entry stands; cleared past ``size`` entries."""

    def __init__(self, make, size: int = 4096):
        self.make, self.size, self.memo = make, size, {}

    def __call__(self, obj):
        seen = self.memo.get(id(obj))
        if seen is not None and seen[0] is obj:
            return seen[1]
        return self.add(obj)

    def add(self, obj):
        value = self.make(obj)
        if len(self.memo) > self.size:
            self.memo.clear()
        self.memo[id(obj)] = (obj, value)
        return value


@functools.lru_cache(maxsize=4096)
def _scalar_text(kind: type, value) -> str:  # typed: 1, 1.0 and True are three texts
    if kind is int or (kind is float and math.isfinite(value)):
        return repr(value)  # what json writes of them
    return dumps(value)


def section_text(section, drop: tuple[str, ...] = ()) -> str:
    """``dumps`` of a config section less the ``drop`` keys, once per distinct section object."""
    if isinstance(section, dict):
        if drop not in _TEXTS:
            _TEXTS[drop] = ByIdentity(lambda s: _dict_text({k: v for k, v in s.items() if k not in drop}))
        seen = _TEXTS[drop].memo.get(id(section))  # ByIdentity's own lookup, inline: the hot path
        return seen[1] if seen is not None and seen[0] is section else _TEXTS[drop].add(section)
    if isinstance(section, (list, tuple)):
        return dumps(section)
    try:
        return _scalar_text(type(section), section)
    except TypeError:  # unhashable
        return dumps(section)


def _dict_text(data: dict) -> str:
    """``dumps(data)``; a flat section of scalars (most are) from its values' cached texts."""
    if any(isinstance(v, (dict, list, tuple)) or not isinstance(k, str) for k, v in data.items()):
        return dumps(data)
    try:
        return _object_text({k: _scalar_text(type(v), v) for k, v in data.items()})
    except TypeError:  # an unhashable value
        return dumps(data)


_TEXTS: dict[tuple[str, ...], ByIdentity] = {}  # dropped keys -> the memo of texts without them
