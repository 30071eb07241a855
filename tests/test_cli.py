"""The command line as a user meets it: exit codes, JSON purity, clear errors."""
import json
import subprocess
import sys

import pytest

from mortar_bench.cli import main
from mortar_bench.tasks import TASKS


def run(*args):
    return subprocess.run([sys.executable, "-m", "mortar_bench.cli", *args], capture_output=True, text=True)


def test_list_json_has_every_task_and_backend(capsys):
    assert main(["list", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [t["name"] for t in data["tasks"]] == list(TASKS)
    assert {"name": "mujoco", "installed": True}.items() <= data["backends"][0].items()
    peg = next(t for t in data["tasks"] if t["name"] == "peg_in_hole")
    assert peg["specs"] == {"standard": "□[4s, 5s] (d <= 0.12)"}


def test_list_table_aligns_every_repairer_description_whatever_the_name_length(capsys):
    from mortar_bench.repairers import repairer_entries

    assert main(["list"]) == 0
    lines = capsys.readouterr().out.split("Repairers\n")[1].splitlines()
    names = list(repairer_entries())
    assert [line.split()[0] for line in lines] == names
    width = max(map(len, names))
    # every description starts in one column, just after the longest name and one space
    assert {(line[2 + width], line[3 + width] != " ") for line in lines} == {(" ", True)}


def test_rollout_json_is_one_object_and_nothing_else():
    proc = run("rollout", "--task", "point_reach", "--episodes", "2", "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["episodes"] == 2 and report["policy"] == "scripted"
    assert set(report["specs"]) == {"standard", "strict"}
    assert report["specs"]["standard"]["success_rate"] == 1.0
    assert proc.stderr == ""


def test_rollout_table():
    proc = run("rollout", "--task", "ball_catch", "--episodes", "1", "--policy", "random")
    assert proc.returncode == 0
    assert "standard" in proc.stdout and "control steps/s" in proc.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["rollout", "--task", "stacking"], "unknown task 'stacking'; choose one of: point_reach"),
        (["rollout", "--task", "cube_stack", "--backend", "isaac"], "unknown backend 'isaac'; installed backends: mujoco"),
        (["rollout", "--task", "cube_stack", "--policy", "ppo"], "unknown policy 'ppo'; choose one of: scripted, random"),
        (["rollout", "--task", "cube_stack", "--episodes", "0"], "argument --episodes: must be at least 1"),
        (["rq1", "--tasks", "point_reach,stacking"], "unknown task 'stacking'; choose from: point_reach"),
        (["rq1", "--policies", "scripted,zoo:sac"], "unknown policy 'zoo:sac'"),
        (["sweep", "--executor", "dask"], "unknown executor 'dask'; choose one of: local, ray"),
        (["sweep", "--heartbeat", "-1"], "--heartbeat -1: give seconds between heartbeats, or 0 for none"),
    ],
)
def test_bad_names_exit_2_with_the_choices_and_no_traceback(args, message):
    proc = run(*args)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_zoo_lists_the_manifest_and_rollout_uses_it():
    from mortar_bench.policies.zoo import manifest

    proc = run("zoo", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout) == manifest()
    if not manifest():
        pytest.skip("the zoo is empty")
    table = run("zoo", "--markdown").stdout.splitlines()
    assert len(table) == 2 + len(manifest()) and table[0].startswith("| backend | task | algo |")
    row = manifest()[0]
    proc = run("rollout", "--backend", row["backend"], "--task", row["task"], "--policy", f"zoo:{row['algo']}",
               "--episodes", "2", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["specs"]["standard"]["episodes"] == 2


def test_a_policy_missing_from_the_zoo_is_a_clear_error(tmp_path, monkeypatch, capsys):
    from mortar_bench.policies import zoo

    # an empty zoo: the shipped one holds every policy
    monkeypatch.setattr(zoo, "MANIFEST", tmp_path / "manifest.json")
    assert main(["rollout", "--backend", "pybullet", "--task", "ball_catch", "--policy", "zoo:trpo"]) == 2
    assert "no trpo policy for ball_catch on pybullet; train one with: mortar-bench train" in capsys.readouterr().err


def test_zoo_replay_reports_each_spec_and_fails_when_the_recording_is_not_reproduced(tmp_path, monkeypatch, capsys):
    from mortar_bench.policies import zoo

    row = zoo.zoo_row("pybullet", "point_reach", "ppo")  # PyBullet replays exactly on every machine measured
    assert main(["zoo", "--replay", "pybullet:point_reach:ppo", "--episodes", "3", "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(l["row"], l["spec"], l["agrees"]) for l in lines] == [
        ("pybullet_point_reach_ppo", "standard", True), ("pybullet_point_reach_ppo", "strict", True)]
    assert all(l["diverged"] == 0 and l["success_recorded"] == l["success_replayed"] for l in lines)

    shifted = {**row, "eval_robustness": {s: [r + 0.01 for r in v] for s, v in row["eval_robustness"].items()}}
    (tmp_path / "manifest.json").write_text(json.dumps([shifted]))
    monkeypatch.setattr(zoo, "MANIFEST", tmp_path / "manifest.json")
    assert main(["zoo", "--replay", "pybullet", "--episodes", "3"]) == 1
    out = capsys.readouterr().out
    assert out.count("DISAGREES: 3 of 3 episodes differ by more than 1e-06") == 2, out


@pytest.mark.parametrize("args, message", [
    (["--replay", "gazebo"], "no rows for 'gazebo'; give all, one of mujoco, pybullet, robosuite"),
    (["--replay", "pybullet:point_reach"], "--replay takes BACKEND:TASK:ALGO"),
    (["--replay", "pybullet:reach:ppo"], "unknown task 'reach'; choose one of: point_reach, cube_stack"),
    (["--replay", "pybullet:point_reach:sac"], "unknown algorithm 'sac'; choose one of: ppo, trpo"),
    (["--replay", "pybullet", "--episodes", "0"], "--episodes must be between 1 and 100"),
])
def test_zoo_replay_refuses_bad_input_naming_the_choices(args, message, capsys):
    assert main(["zoo", *args]) == 2
    assert message in capsys.readouterr().err
