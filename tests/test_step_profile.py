"""The step profile: every stage timed once, the engine's calls caught."""
import pytest

from mortar_bench.step_profile import STAGES, main, profile_task


@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_stages_add_up_and_the_physics_is_timed(backend):
    pytest.importorskip(backend)
    parts = profile_task(backend, "point_reach", episodes=1)
    assert set(parts) == set(STAGES) | {"step"}
    # no stage counted twice: the remainders left after the timed parts are not negative
    assert parts["env.step (rest)"] > 0 and parts["backend.advance (rest)"] >= 0
    # the engine and the adapter's Python both take real time inside the step
    assert 0.1 * parts["step"] < parts["physics"] < parts["step"]
    assert parts["backend.apply"] > 0 and parts["task.observe"] > 0


def test_an_unknown_backend_is_named_with_the_choices(capsys):
    with pytest.raises(SystemExit):
        main(["--backends", "gazebo"])
    err = capsys.readouterr().err
    assert "gazebo" in err and "mujoco, pybullet" in err
