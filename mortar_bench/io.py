"""File output that never leaves a half-written result behind."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is for secrets; results are for sharing
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise
    return target


def write_atomic(path: str | os.PathLike, text: str) -> Path:
    """Text form of :func:`write_atomic_bytes` (UTF-8)."""
    return write_atomic_bytes(path, text.encode("utf-8"))
