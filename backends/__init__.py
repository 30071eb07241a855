"""Simulator adapters and the registry that finds them by name."""
from mortar_bench.backends.base import Backend, SimulationError
from mortar_bench.backends.registry import (
    ENTRY_POINT_GROUP,
    BackendEntry,
    BackendNotInstalledError,
    backend_entries,
    get_backend,
    register_backend,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "Backend",
    "BackendEntry",
    "BackendNotInstalledError",
    "SimulationError",
    "backend_entries",
    "get_backend",
    "register_backend",
]
