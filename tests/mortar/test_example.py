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


def test_the_fit_gap_example_sees_what_the_running_robustness_carries():
    """A point_reach-shaped dataset whose label is the strict spec's running robustness plus
    noise: trees that read it rank the undecided pairs well, trees without it cannot."""
    import numpy as np

    from mortar_bench.mortar.dataset import Dataset
    from mortar_bench.tasks import get_task

    spec = importlib.util.spec_from_file_location("fit_gap", EXAMPLE.parent / "fit_gap.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    task, rng = get_task("point_reach"), np.random.default_rng(0)
    trajectories, length = 120, 20
    obs = rng.normal(0, 1, (trajectories, length, task.obs_dim))
    running = task.feature_slice("running_robustness")
    obs[:, :, running] = -np.abs(rng.normal(0, 0.05, (trajectories, 1, 1)))  # ◇ not met yet: every pair undecided
    scores = obs[:, 0, running.start + list(task.specs).index("strict")] + 0.02 + rng.normal(0, 0.005, trajectories)
    dataset = Dataset(obs.reshape(-1, task.obs_dim).astype(np.float32),
                      rng.uniform(-1, 1, (trajectories * length, task.action_dim)).astype(np.float32),
                      np.repeat(np.arange(trajectories, dtype=np.int32), length),
                      {"strict": scores, "standard": scores}, {"task": "point_reach", "backend": "none", "policy": "none"})
    found = module.main(dataset, "strict", max_epochs=30)
    assert found["trees on (s, a)"][1] > 0.9 and found["trees on (s, a) without the running robustness"][1] < 0.7
