"""Files written whole or not at all: each under a temporary name beside it
(``.NAME.PID.tmp``, which names its writer), then renamed into place. A full disk or a
read-only folder raises ``OSError`` and leaves the old file, if any, as it was."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic(path: Path) -> Iterator[Path]:
    """The temporary path to write ``path``'s contents to; renamed to ``path`` when the block
    ends normally, removed when it raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomically(path: Path, data: bytes) -> None:
    """``data`` as the whole of ``path`` (rerun's own file sink would wait forever on a full disk)."""
    with atomic(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
