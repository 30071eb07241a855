"""The experiment harness: cells (one comparison of methods on one backend, task, policy,
spec, seed and fault), their fault scenarios, cache, statistics and result files."""
from mortar_bench.harness.cache import Cache
from mortar_bench.harness.cell import CellConfig, CellResult, run_cell
from mortar_bench.harness.faults import FAULTS, Fault
from mortar_bench.harness.profiles import PROFILES, Profile, get_profile

__all__ = ["Cache", "CellConfig", "CellResult", "FAULTS", "Fault", "PROFILES", "Profile", "get_profile", "run_cell"]
