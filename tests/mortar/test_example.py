"""The README's plain-gymnasium example: MORTAR raises the noisy swing-up's success.

Measured with the example's default 150 trajectories: 0.58 without repair, 0.98 with it
over 100 evaluation episodes (0.81 with 200 trajectories; with 60 trajectories repair
*lowered* success to 0.03, which the README reports). The margin asserted is half the
measured gain, and a repair that did nothing or the wrong thing fails it."""
import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).parents[2] / "examples" / "pendulum_repair.py"


def test_pendulum_example_repair_raises_success():
    spec = importlib.util.spec_from_file_location("pendulum_repair", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(150)
    assert 0.4 <= result["noisy success"] <= 0.7  # the noise makes the policy fail about half the time
    assert result["with repair"] >= result["without repair"] + 0.2, result
