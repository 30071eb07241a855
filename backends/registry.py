"""Find backends by name: the built-in adapters plus third-party ones that packages
declare under the ``mortar_bench.backends`` entry-point group."""
from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass
from importlib.metadata import entry_points


from mortar_bench.backends.base import Backend
from mortar_bench.tasks import UnknownNameError

ENTRY_POINT_GROUP = "mortar_bench.backends"


@dataclass(frozen=True)
class BackendEntry:
    """Where a backend lives and what it needs, known without importing it."""

    name: str
    target: str | type[Backend]  # "package.module:ClassName", or the class itself
    requires: tuple[str, ...] = ()  # importable top-level modules
    extra: str | None = None  # pip extra that installs them
    source: str = "builtin"

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(m for m in self.requires if importlib.util.find_spec(m) is None)

    @property
    def installed(self) -> bool:
        return not self.missing

    def load(self) -> type[Backend]:
        if self.missing:
            hint = f"pip install 'mortar-bench[{self.extra}]'" if self.extra else f"pip install {' '.join(self.missing)}"
            raise BackendNotInstalledError(
                f"backend {self.name!r} needs the package(s) {', '.join(self.missing)}; install with: {hint}"
            )
        if isinstance(self.target, type):
            cls = self.target
        else:
            module_name, _, attr = self.target.partition(":")
            cls = getattr(importlib.import_module(module_name), attr)
        if not (isinstance(cls, type) and issubclass(cls, Backend)):
            raise TypeError(f"{self.target} (backend {self.name!r}) is not a mortar_bench Backend subclass")
        return cls


class BackendNotInstalledError(ImportError):
    """A known backend whose simulator package is not installed."""


BUILTIN_BACKENDS: tuple[BackendEntry, ...] = (
    BackendEntry("mujoco", "mortar_bench.backends.mujoco:MujocoBackend", ("mujoco",), "mujoco"),
    BackendEntry("pybullet", "mortar_bench.backends.pybullet:PybulletBackend", ("pybullet",), "pybullet"),
    BackendEntry("robosuite", "mortar_bench.backends.robosuite:RobosuiteBackend", ("robosuite",), "robosuite"),
)

_registered: dict[str, BackendEntry] = {}


def register_backend(name: str, target: str | type[Backend], requires: tuple[str, ...] = (),
                     replace: bool = False) -> None:
    """Register an adapter at run time (entry points do the same for installed packages).

    Raises ``ValueError`` if ``name`` is taken (a built-in, an entry point or an earlier
    registration) unless ``replace`` is true: a silent no-op would run the old adapter."""
    if not replace and name in backend_entries():
        raise ValueError(f"a backend named {name!r} exists already ({backend_entries()[name].source}); "
                         "pass replace=True to replace it")
    _registered[name] = BackendEntry(name, target, requires, source="runtime")


def backend_entries() -> dict[str, BackendEntry]:
    """Every known backend, built-in first; an entry point may not shadow a built-in, a
    run-time registration (which had to ask for ``replace``) shadows both."""
    entries = {e.name: e for e in BUILTIN_BACKENDS}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        entries.setdefault(ep.name, BackendEntry(ep.name, ep.value, source=f"entry point ({ep.dist.name if ep.dist else '?'})"))
    entries.update(_registered)
    return entries


def get_backend(name: str) -> type[Backend]:
    entries = backend_entries()
    if name not in entries:
        installed = [n for n, e in entries.items() if e.installed]
        raise UnknownNameError(
            f"unknown backend {name!r}; installed backends: {', '.join(installed) or 'none'}"
            f" (known: {', '.join(entries)})"
        )
    return entries[name].load()


