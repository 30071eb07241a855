"""Every kind of file the command line reads fails cleanly: one line
``mortar-bench: error: FILE: ...``, exit 2, no traceback and nothing written, whether the
file is missing, empty, truncated, of another kind, of an old format or carrying pickles."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from mortar_bench.cli import main
from mortar_bench.mortar import fit
from mortar_bench.policies import hyperparams, zoo
from tests.mortar.synthetic import synthetic_dataset


def _dataset(folder: Path) -> Path:
    return synthetic_dataset(trajectories=20, length=5).save(folder / "data.npz")


def _predictor(folder: Path) -> Path:
    return fit(synthetic_dataset(trajectories=20, length=5), max_epochs=2).save(folder / "model.pt")


def _safety_layer(folder: Path) -> Path:
    """A layer of the shape `fit-safeexp` writes (untrained weights: reading it is what is tested)."""
    from mortar_bench.baselines.safeexp import SafetyLayer
    from mortar_bench.tasks import get_task

    obs_dim, rng = get_task("point_reach").obs_dim, np.random.default_rng(0)
    layers = [(rng.normal(size=(8, obs_dim)), np.zeros(8)), (rng.normal(size=(3, 8)), np.zeros(3))]
    meta = {"task": "point_reach", "backend": "mujoco", "spec": "standard", "policy": "scripted", "sigma": 0.5,
            "act_dim": 3, "constraints": 1, "action_low": [-1.0] * 3, "action_high": [1.0] * 3}
    return SafetyLayer(layers, np.zeros(obs_dim), np.ones(obs_dim), meta).save(folder / "layer.pt")


def _policy(folder: Path) -> Path:
    for name in ("mujoco_point_reach_ppo.zip", "mujoco_point_reach_ppo_normalizer.npz"):
        shutil.copy(zoo.ZOO / name, folder / name.replace("mujoco_point_reach_ppo", "mine"))
    return folder / "mine.zip"


def _normalizer(folder: Path) -> Path:
    return _policy(folder).with_name("mine_normalizer.npz")


def _manifest(folder: Path) -> Path:
    return Path(shutil.copy(zoo.MANIFEST, folder / "manifest.json"))


def _toml(folder: Path) -> Path:
    for name in ("ppo.toml", "trpo.toml"):
        shutil.copy(hyperparams.FOLDER / name, folder / name)
    return folder / "ppo.toml"


def _collect_json(folder: Path) -> Path:
    """The collect half of an RQ1 cell (its fit half beside it), which rq1-report reads."""
    (folder / "mujoco_cube_stack_fit.json").write_text(json.dumps({"specs": {"standard": {
        "accuracy": 0.8, "f1": 0.7, "roc_auc": 0.9, "mse": 0.01, "unsafe_predicted_safe": 0.2}}}))
    path = folder / "mujoco_cube_stack_collect.json"
    path.write_text(json.dumps({"trajectories": 10, "sigma": 0.5, "standard": {"success_rate": 0.6}}))
    return path


def _benchmark_json(folder: Path) -> Path:
    path = folder / "bench.json"
    path.write_text(json.dumps({"benchmarks": [{"extra_info": {
        "backend": "mujoco", "task": "point_reach", "step_us": 250.0, "raw_physics_us": 100.0,
        "overhead_fraction": 0.6, "steps_per_second": 4000.0}}]}))
    return path


#: kind -> (make a valid file in a folder, the command that reads it, how to point the code at it)
KINDS = {
    "dataset": (_dataset, lambda f, out: ["fit", "--dataset", str(f), "--out-dir", str(out)], None),
    "predictor": (_predictor, lambda f, out: ["repair-eval", "--predictor", str(f), "--jobs", "1"], None),
    "safety layer": (_safety_layer, lambda f, out: ["repair-eval", "--safety-layer", str(f), "--jobs", "1"], None),
    "policy zip": (_policy, lambda f, out: ["rollout", "--task", "point_reach", "--trust-policy", str(f), "--algo",
                                            "ppo"], None),
    "normaliser": (_normalizer, lambda f, out: ["rollout", "--task", "point_reach", "--trust-policy",
                                                str(f.with_name("mine.zip")), "--algo", "ppo"], None),
    "manifest": (_manifest, lambda f, out: ["zoo"], lambda mp, f: mp.setattr(zoo, "MANIFEST", f)),
    "hyper-parameters": (_toml, lambda f, out: ["train", "--task", "point_reach", "--algo", "ppo", "--run-dir",
                                                str(out / "run")], lambda mp, f: mp.setattr(hyperparams, "FOLDER", f.parent)),
    "rq1 result": (_collect_json, lambda f, out: ["rq1-report", "--folder", str(f.parent), "--out", str(out / "rq1.md")],
                   None),
    "benchmark result": (_benchmark_json, lambda f, out: ["backends-report", "--episodes", "1", "--out", str(out),
                                                          "--benchmarks", str(f)], None),
}


def _missing(path: Path) -> None:
    path.unlink()


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _truncated(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: max(1, path.stat().st_size // 2)])


def _other_kind(path: Path) -> None:
    """A well-formed file of another kind: a torch checkpoint where an .npz is expected, an
    .npz dataset (itself a zip archive) anywhere else."""
    if path.suffix == ".npz":
        torch.save({"weights": torch.zeros(3)}, path)
    else:
        path.write_bytes(synthetic_dataset(trajectories=3, length=2).save(path.with_name("other.npz")).read_bytes())


def _old_version(path: Path) -> None:
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
        meta = json.loads(str(arrays["meta"]))
        del meta["format_version"]
        arrays["meta"] = np.array(json.dumps(meta))
        np.savez(path, **arrays)
    else:
        blob = torch.load(path, weights_only=True)
        meta = json.loads(blob["meta"])
        meta["format_version"] = 1
        torch.save({**blob, "meta": json.dumps(meta)}, path)


class _Exploit:
    def __reduce__(self):
        return (print, ("this must never run",))


def _pickles(path: Path) -> None:
    if path.suffix == ".npz":
        np.savez(path, obs=np.array([object()], dtype=object), meta=np.array("{}"))
    else:
        torch.save({"meta": _Exploit()}, path)


CORRUPTIONS = {"missing": _missing, "empty": _empty, "truncated": _truncated, "other kind": _other_kind,
               "old version": _old_version, "pickles": _pickles}
CASES = [(k, c) for k in KINDS for c in CORRUPTIONS
         if (c != "old version" or k in ("dataset", "predictor")) and (c != "pickles" or k in ("dataset", "predictor", "safety layer", "normaliser"))
         and (k, c) != ("manifest", "missing")]  # no manifest is an empty zoo, not an error


def _set_up(kind, tmp_path, monkeypatch):
    """A valid file of ``kind`` in tmp_path/files, the code pointed at it, and an empty output folder."""
    make, _, point = KINDS[kind]
    files, out = tmp_path / "files", tmp_path / "out"
    files.mkdir()
    out.mkdir()
    path = make(files)
    if point:
        point(monkeypatch, path)
    return path, out


@pytest.mark.parametrize("kind, corruption", CASES, ids=[f"{k}-{c}" for k, c in CASES])
def test_a_bad_input_file_is_one_clear_line_and_exit_2(kind, corruption, tmp_path, monkeypatch, capsys):
    command = KINDS[kind][1]
    path, out = _set_up(kind, tmp_path, monkeypatch)
    CORRUPTIONS[corruption](path)
    assert main(command(path, out)) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mortar-bench: error: {path}: "), captured.err
    assert "expected" in lines[0] and ("make" in lines[0].lower() or "restore" in lines[0].lower())
    assert "this must never run" not in captured.out
    assert list(out.iterdir()) == []  # nothing written


@pytest.mark.parametrize("kind", list(KINDS))
def test_the_valid_file_is_accepted(kind, tmp_path, monkeypatch, capsys):
    """The cases above fail because of the corruption, not because of the set-up."""
    command = KINDS[kind][1]
    if kind in ("hyper-parameters", "benchmark result", "predictor", "safety layer"):
        pytest.skip("reading it starts a long job (training, a rollout grid, repair episodes)")
    path, out = _set_up(kind, tmp_path, monkeypatch)
    args = command(path, out)
    if kind in ("policy zip", "normaliser"):
        args += ["--episodes", "1"]
    assert main(args) == 0, capsys.readouterr().err
