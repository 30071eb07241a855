"""Content-keyed cache of what cells share: noise levels, datasets, fitted models, and the
original policy's episodes. A key is the SHA-256 of everything that decides the artefact
(backend, task, the policy file's checksum, spec, profile sizes, seeds) plus a digest of
the code that makes it, so an artefact is reused exactly when remaking it would give the
same thing, and goes stale by itself when the code or a zoo policy changes."""
from __future__ import annotations

import hashlib
import importlib
import json
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, TypeVar

from mortar_bench.io import write_atomic

T = TypeVar("T")
DEFAULT_DIR = Path(".cache/harness")

#: the source that decides each kind of artefact: editing the harness's result format or the
#: report never invalidates a dataset, editing a backend invalidates everything made with it
_DATA = ("mortar_bench.tasks", "mortar_bench.backends", "mortar_bench.policies", "mortar_bench.env",
         "mortar_bench.rollout", "mortar_bench.mortar.collect", "mortar_bench.mortar.dataset")
_EPISODES = (*_DATA, "mortar_bench.harness.faults", "mortar_bench.mortar.repair", "mortar_bench.repairers")
CODE_OF: dict[str, tuple[str, ...]] = {
    "noise": _DATA,
    "dataset": _DATA,
    "branches": (*_DATA, "mortar_bench.mortar.branches"),
    "predictor": ("mortar_bench.mortar.predictor",),  # plus its dataset's key, which holds the dataset's code
    "safety_layer": ("mortar_bench.baselines.safeexp", "mortar_bench.tasks"),
    "episodes": _EPISODES,
    # settings chosen on validation episodes are made by the same code as the episodes
    **dict.fromkeys(("bim_settings", "cf_settings", "select_settings", "sign_select_settings", "nm_select_settings",
                     "union_select_settings", "validation"), _EPISODES),
}


@lru_cache(maxsize=None)
def code_digest(kind: str | None = None) -> str:
    """SHA-256 (16 hex digits) of the source files that make artefacts of ``kind`` (all
    kinds together when None): a module's file, or every file of a package."""
    names = sorted({n for ns in CODE_OF.values() for n in ns}) if kind is None else CODE_OF[kind]
    files: set[Path] = set()
    for name in names:
        module = Path(importlib.import_module(name).__file__)
        files |= set(module.parent.rglob("*.py")) if module.name == "__init__.py" else {module}
    digest = hashlib.sha256()
    for path in sorted(files):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_key(kind: str, fields: dict[str, Any]) -> str:
    text = json.dumps({"kind": kind, "code": code_digest(kind), **fields}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class Cache:
    """``get(kind, fields, make, save, load, suffix)``: the artefact for ``fields``, made
    and stored once. ``fresh`` remakes (and overwrites) instead of reading."""

    def __init__(self, folder: str | Path = DEFAULT_DIR, fresh: bool = False) -> None:
        self.folder, self.fresh = Path(folder), fresh
        self.made: list[str] = []  # keys made by this instance (the rest were reused)

    def path(self, kind: str, fields: dict[str, Any], suffix: str) -> Path:
        return self.folder / kind / f"{cache_key(kind, fields)}{suffix}"

    def get(self, kind: str, fields: dict[str, Any], make: Callable[[], T], save: Callable[[T, Path], Any],
            load: Callable[[Path], T], suffix: str) -> tuple[T, Path]:
        path = self.path(kind, fields, suffix)
        if path.exists() and not self.fresh:
            return load(path), path
        value = make()
        save(value, path)
        # what the key stands for, beside the artefact, for people reading the cache
        write_atomic(path.with_suffix(".key.json"), json.dumps({"kind": kind, "code": code_digest(kind), **fields},
                                                               indent=1, sort_keys=True, default=str))
        self.made.append(path.name)
        return value, path

    def get_json(self, kind: str, fields: dict[str, Any], make: Callable[[], T]) -> T:
        value, _ = self.get(kind, fields, make, lambda v, p: write_atomic(p, json.dumps(v)),
                            lambda p: json.loads(p.read_text()), ".json")
        return value
