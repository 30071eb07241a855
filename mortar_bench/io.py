"""File input and output: writes that never leave a half-written result behind, and reads
that fail with one line naming the file, what was expected and how to make one.

Every file the command line reads goes through :func:`check_file`, :func:`read_json`,
:func:`read_npz` or :func:`read_toml`, so a missing, empty, truncated, foreign or
pickle-carrying file is an :class:`InputFileError` (exit 2), never a library traceback."""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import tomllib
import zipfile
from pathlib import Path
from typing import Any, Iterable

import numpy as np


class InputFileError(ValueError):
    """An input file that cannot be used; the message is ``FILE: problem; expected ...; remedy``."""

    def __init__(self, path: str | os.PathLike, problem: str, expected: str, remedy: str) -> None:
        self.path = Path(path)
        super().__init__(f"{path}: {problem}; expected {expected}. {remedy}")


def sha256(path: str | os.PathLike) -> str:
    """Hex digest of a file's bytes: the gate in front of every pickle-carrying file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_file(path: str | os.PathLike, expected: str, remedy: str) -> Path:
    """``path`` as a Path if it is a non-empty regular file."""
    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "no such file", expected, remedy)
    if not path.is_file():
        raise InputFileError(path, "not a regular file", expected, remedy)
    if path.stat().st_size == 0:
        raise InputFileError(path, "the file is empty", expected, remedy)
    return path


def read_json(path: str | os.PathLike, expected: str, remedy: str, kind: type = dict,
              keys: Iterable[str] = ()) -> Any:
    """Parsed JSON of type ``kind``; a dict must hold ``keys`` (each list item too, for a list)."""
    path = check_file(path, expected, remedy)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputFileError(path, f"not valid JSON ({err})", expected, remedy) from None
    if not isinstance(data, kind):
        raise InputFileError(path, f"holds a JSON {type(data).__name__}, not a {kind.__name__}", expected, remedy)
    keys = tuple(keys)
    for item in (data if isinstance(data, list) else [data]):
        missing = [k for k in keys if not isinstance(item, dict) or k not in item]
        if missing:
            raise InputFileError(path, f"has no {', '.join(missing)}", expected, remedy)
    return data


def read_npz(path: str | os.PathLike, expected: str, remedy: str, keys: Iterable[str] = ()) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, loaded eagerly without pickle support."""
    path = check_file(path, expected, remedy)
    with path.open("rb") as handle:
        if handle.read(4) != b"PK\x03\x04":  # every .npz is a zip archive
            raise InputFileError(path, "not an .npz archive", expected, remedy)
    try:
        with np.load(path, allow_pickle=False) as f:
            if not hasattr(f, "files"):
                raise InputFileError(path, "a single .npy array, not an .npz archive", expected, remedy)
            arrays = {k: f[k] for k in f.files}
    except InputFileError:
        raise
    except ValueError as err:  # object arrays or a pickle: never loaded
        problem = "it holds pickled Python objects, which are never loaded" if "pickle" in str(err) else str(err)
        raise InputFileError(path, problem, expected, remedy) from None
    except (OSError, EOFError, zipfile.BadZipFile) as err:
        raise InputFileError(path, f"not a readable .npz archive ({err})", expected, remedy) from None
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise InputFileError(path, f"has no array {', '.join(missing)}", expected, remedy)
    return arrays


def read_torch(path: str | os.PathLike, expected: str, remedy: str) -> Any:
    """A ``torch.save`` file of tensors and plain containers only (``weights_only=True``)."""
    import pickle

    import torch

    path = check_file(path, expected, remedy)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise InputFileError(path, "it holds pickled Python objects beyond tensors, which are never loaded",
                             expected, remedy) from None
    except Exception as err:  # torch's zip and pickle readers raise many kinds on damaged bytes
        detail = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise InputFileError(path, f"not a torch checkpoint ({detail})", expected, remedy) from None


def read_toml(path: str | os.PathLike, expected: str, remedy: str) -> dict[str, Any]:
    path = check_file(path, expected, remedy)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise InputFileError(path, f"not valid TOML ({err})", expected, remedy) from None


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
