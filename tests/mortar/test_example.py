"""The README's plain-gymnasium example keeps working (fewer trajectories than its default)."""
import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).parents[2] / "examples" / "pendulum_repair.py"


def test_pendulum_example_runs_end_to_end():
    spec = importlib.util.spec_from_file_location("pendulum_repair", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(60)
    assert 0 < result["noisy success"] < 1
    assert 0 <= result["with repair"] <= 1 and 0 <= result["without repair"] <= 1
