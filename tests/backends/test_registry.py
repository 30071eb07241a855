"""Finding backends: built-ins, runtime registration, missing packages, entry points."""
import numpy as np
import pytest

import mortar_bench
from mortar_bench.backends import Backend, BackendEntry, BackendNotInstalledError, backend_entries, get_backend
from mortar_bench.backends import registry
from mortar_bench.tasks.spec import BodyState, SimState


class KinematicToyBackend(Backend):
    """Moves the TCP exactly as commanded; objects sit where they were placed."""

    name = "toy"

    def reset(self, initial):
        self.time, self.tcp = 0.0, np.asarray(initial.tcp_pos, float).copy()
        self.objects = {o.name: np.asarray(initial.object_pos.get(o.name, self.tcp + o.held_offset), float)
                        for o in self.task.objects}
        self.velocity = np.zeros(3)
        return self.read()

    def apply(self, command):
        self.velocity = np.asarray(command.tcp_velocity)

    def advance(self):
        self.tcp = self.tcp + self.velocity * self.task.dt
        self.time += self.task.dt

    def read(self):
        bodies = {n: BodyState(p, np.array([1.0, 0, 0, 0]), np.zeros(3)) for n, p in self.objects.items()}
        return SimState(self.time, self.tcp.copy(), self.velocity.copy(), 0.0, bodies)


def test_builtin_mujoco_is_found():
    from mortar_bench.backends.mujoco import MujocoBackend

    assert get_backend("mujoco") is MujocoBackend
    assert backend_entries()["mujoco"].installed


def test_missing_simulator_names_the_extra(monkeypatch):
    entry = BackendEntry("fakesim", "nowhere:Nothing", ("surely_not_installed_pkg",), "fakesim")
    monkeypatch.setattr(registry, "BUILTIN_BACKENDS", registry.BUILTIN_BACKENDS + (entry,))
    with pytest.raises(BackendNotInstalledError, match=r"pip install 'mortar-bench\[fakesim\]'"):
        get_backend("fakesim")


def test_runtime_registration_gives_a_working_env(monkeypatch):
    monkeypatch.setattr(registry, "_registered", {})
    registry.register_backend("toy", KinematicToyBackend)
    env = mortar_bench.make("point_reach", backend="toy")
    env.reset(seed=0)
    start = env.backend.tcp.copy()
    env.step(np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(env.backend.tcp - start, [0.5 / 60, 0, 0])


def test_entry_points_are_discovered(monkeypatch):
    class FakeEntryPoint:
        name, value, dist = "toy_ep", f"{__name__}:KinematicToyBackend", None

    monkeypatch.setattr(registry, "entry_points", lambda group: [FakeEntryPoint] if group == registry.ENTRY_POINT_GROUP else [])
    assert get_backend("toy_ep") is KinematicToyBackend
    assert backend_entries()["toy_ep"].source.startswith("entry point")


def test_a_non_backend_target_is_refused(monkeypatch):
    monkeypatch.setattr(registry, "_registered", {})
    registry.register_backend("bad", "numpy:ndarray")
    with pytest.raises(TypeError, match="not a mortar_bench Backend"):
        get_backend("bad")
