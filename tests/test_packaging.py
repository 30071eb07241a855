"""The wheel, installed outside the checkout, carries the top-level task, backend and
baseline folders under their namespaced import names, with the MuJoCo assets and the zoo."""
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).parents[1]


def test_wheel_installs_the_namespaced_layout_and_runs_outside_the_checkout(tmp_path):
    wheels, target, elsewhere = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
                            "-q", "-w", str(wheels)], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    (wheel,) = wheels.glob("mortar_bench-*.whl")
    install = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                              str(wheel)], capture_output=True, text=True)
    assert install.returncode == 0, install.stderr
    assert not (target / "tasks").exists() and not (target / "backends").exists()  # nothing generic installed
    code = textwrap.dedent("""
        import json, mortar_bench, mortar_bench.baselines
        from mortar_bench.backends.mujoco import MujocoBackend
        from mortar_bench.cli import main
        print(mortar_bench.__file__)
        print(MujocoBackend.__module__)
        main(["rollout", "--backend", "mujoco", "--task", "point_reach", "--policy", "zoo:ppo", "--episodes", "1",
              "--json"])
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, capture_output=True, text=True,
                          env={"PYTHONPATH": str(target), "PATH": ""})
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith(str(target)), lines[0]  # the wheel's copy, not the checkout's
    assert lines[1] == "mortar_bench.backends.mujoco.backend"
    import json

    assert json.loads(lines[2])["specs"]["standard"]["success_rate"] == 1.0
