"""Finding backends: built-ins, runtime registration, missing packages, entry points."""
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import mortar_bench
from mortar_bench.backends import BackendEntry, BackendNotInstalledError, backend_entries, get_backend
from mortar_bench.backends import registry
from tests.backends.toy_adapter import KinematicToyBackend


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


def test_an_installed_distribution_registers_by_entry_point(tmp_path):
    """A real distribution on sys.path (dist-info with entry_points.txt), as pip installs
    one, is found by name in a fresh interpreter."""
    (tmp_path / "toy_adapter.py").write_text((Path(__file__).with_name("toy_adapter.py")).read_text())
    dist = tmp_path / "mortar_toy-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mortar-toy\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[mortar_bench.backends]\ntoy = toy_adapter:KinematicToyBackend\n")
    code = textwrap.dedent("""
        import numpy as np, mortar_bench
        from mortar_bench.backends import backend_entries
        print(backend_entries()["toy"].source)
        env = mortar_bench.make("point_reach", backend="toy")
        env.reset(seed=0)
        start = env.backend.tcp.copy()
        env.step(np.array([0.0, 1.0, 0.0]))
        print(round(float(env.backend.tcp[1] - start[1]), 6))
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          env={"PYTHONPATH": str(tmp_path), "PATH": ""})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["entry", "point", "(mortar-toy)", str(round(0.5 / 60, 6))]


def test_a_non_backend_target_is_refused(monkeypatch):
    monkeypatch.setattr(registry, "_registered", {})
    registry.register_backend("bad", "numpy:ndarray")
    with pytest.raises(TypeError, match="not a mortar_bench Backend"):
        get_backend("bad")


def test_a_taken_name_is_refused_unless_replaced(monkeypatch):
    monkeypatch.setattr(registry, "_registered", {})
    with pytest.raises(ValueError, match="'mujoco' exists already.*replace=True"):
        registry.register_backend("mujoco", KinematicToyBackend)
    assert get_backend("mujoco").__name__ == "MujocoBackend"
    registry.register_backend("toy", KinematicToyBackend)
    with pytest.raises(ValueError, match="'toy' exists already"):
        registry.register_backend("toy", KinematicToyBackend)
    registry.register_backend("mujoco", KinematicToyBackend, replace=True)
    assert get_backend("mujoco") is KinematicToyBackend
