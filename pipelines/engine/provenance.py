"""What a row says of where it came from: the point's key (``config_hash``), the code that
computed it (``source_hash``, ``code_revision``) and the installed version.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import json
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
    the result: the point's key."""
    if not isinstance(config, dict):
        config = OmegaConf.to_container(config, resolve=True)
    unkeyed = {"hydra", *(k for k in UNKEYED if "." not in k)}
    data = {k: v for k, v in config.items() if k not in unkeyed}
    if "record" in data:
        data["record"] = {k: v for k, v in data["record"].items() if k not in RECORD_UNKEYED}
    pca = data.get("pca", {})
    if "predictor" in pca:  # the file's contents key the point, not its path (None: keys as before)
        path = pca["predictor"]
        data["pca"] = {k: v for k, v in pca.items() if k != "predictor"}
    else:
        path = None
    if pca.get("start") == "learned":  # the predictor's file decides too
        data["predictor"] = shipped_digest() if path is None else file_digest(path)
    return hashlib.sha256(dumps(data).encode()).hexdigest()[:16]


def dumps(data) -> str:
    return json.dumps(data, sort_keys=True, default=str)
