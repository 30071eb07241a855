"""Two tiny cells end to end (MuJoCo point_reach, scripted controller): the pipeline, the
cache shared between them, the result files, and the table's numbers against values
computed here by hand from the per-episode robustness."""
import json
from dataclasses import replace
import math
import shutil

import numpy as np
import pytest

from mortar_bench.harness import Cache, CellConfig, profiles, run_cell
from mortar_bench.harness.cell import CellResult
from mortar_bench.harness.results import finished, read_cell, write_cell
from mortar_bench.report.cells import comparison_table, pooled

# one worker builds this module's shared pipeline once (`make test` runs pytest -n 2 --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_cell")

TINY = profiles.PROFILES["smoke"]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture
def unvalidated_cache(cache_dir, tmp_path):
    """The module's cache without any candidate's validation episodes, so that a test of one
    selector sees every candidate validated, whichever selectors ran before it."""
    private = tmp_path / "cache"
    shutil.copytree(cache_dir, private, ignore=shutil.ignore_patterns("validation"))
    return private


@pytest.fixture(scope="module")
def cells(cache_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("cells")
    results = []
    for spec in ("standard", "strict"):
        config = CellConfig("mujoco", "point_reach", "scripted", spec, methods=("none", "safeexp", "mortar"), profile="smoke")
        cache = Cache(cache_dir)
        result = run_cell(config, cache)
        results.append((result, cache.made, read_cell(write_cell(out, result))))
    return results, out


def test_the_pipeline_runs_and_the_second_cell_reuses_the_first_ones_artefacts(cells):
    (first, made_first, _), (second, made_second, _) = cells[0]
    assert first.status == second.status == "done"
    kinds = lambda made: {m.split(".")[0] for m in made}  # noqa: E731
    assert len(made_first) == 5  # noise level, dataset, predictor, safety layer, original episodes
    assert len(made_second) == 2 and first.pipeline["dataset"] == second.pipeline["dataset"]  # the spec's two models
    assert kinds(made_second) <= {p.split(".")[0] for p in (second.pipeline["predictor"]["file"],
                                                             second.pipeline["safety_layer"]["file"])}
    # the original policy's episodes are the same in both cells: all specs of one set of episodes
    a, b = first.methods["none"], second.methods["none"]
    assert a["robustness_all_specs"] == b["robustness_all_specs"]


def test_every_method_meets_the_same_seeds_and_the_result_holds_what_the_statistics_need(cells):
    result, _, stored = cells[0][0]
    assert stored["config"]["methods"] == ["none", "safeexp", "mortar"] and stored["status"] == "done"
    for m in ("none", "safeexp", "mortar"):
        data = stored["methods"][m]
        assert len(data["robustness"]) == TINY.episodes == data["episodes"]
        assert data["repair_time"]["median_us"] >= 0 and len(data["policy_time"]["quantiles_us"]) == 101
    assert stored["methods"]["none"]["repair_rate"] == 0.0
    assert stored["pipeline"]["predictor"]["test_metrics"]["pairs"] > 0
    assert stored["fault"] == {"name": "none", "side": "plant", "params": {}}
    assert stored["machine"]["cores"] >= 1 and stored["code_digest"]


def _wilson(k, n, z=1.959963984540054):
    p = k / n
    centre, half = (p + z * z / (2 * n)) / (1 + z * z / n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def _mcnemar(b, c):
    n = b + c
    return 1.0 if n == 0 else min(1.0, 2 * sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2**n)


def test_table_and_paired_statistics_match_hand_computed_values(cells):
    stored = [c[2] for c in cells[0]]
    table = comparison_table(pooled(stored), ["none", "safeexp", "mortar"])
    rows = {line.split(" | ")[3]: line.strip("| ").split(" | ") for line in table.splitlines()[2:]}
    assert set(rows) == {"standard", "strict"}
    for cell in stored:
        row = rows[cell["config"]["spec"]]
        ori = np.asarray(cell["methods"]["none"]["robustness"]) > 0
        assert row[6] == str(cell["config"]["seed"])
        for col, m in ((8, "none"), (9, "safeexp"), (10, "mortar")):
            ok = np.asarray(cell["methods"][m]["robustness"]) > 0
            low, high = _wilson(int(ok.sum()), ok.size)
            assert row[col].strip("*") == f"{ok.mean():.2f} [{low:.2f}, {high:.2f}]"
        ok = np.asarray(cell["methods"]["mortar"]["robustness"]) > 0
        gained, lost = int(np.sum(~ori & ok)), int(np.sum(ori & ~ok))
        p = _mcnemar(gained, lost)
        assert row[12].startswith(f"+{gained} −{lost} p={p:.2g}")
        assert cell["methods"]["mortar"]["vs_none"] == pytest.approx({"gained": gained, "lost": lost, "p_value": p})


def test_finished_cells_are_skipped_and_a_degenerate_one_is_recorded_as_failed(cells, cache_dir, tmp_path, monkeypatch):
    from mortar_bench.commands import harness as commands
    from mortar_bench.harness import cell as cell_module

    _, out = cells
    config = CellConfig("mujoco", "point_reach", "scripted", "standard", methods=("none", "safeexp", "mortar"), profile="smoke")
    assert finished(out, config) is not None
    assert finished(out, CellConfig(**{**config.__dict__, "methods": ("none", "nm3")})) is None  # a method it lacks
    monkeypatch.setattr(cell_module, "run_cell", None)  # any attempt to run would fail
    monkeypatch.setattr(commands, "run_cell", None, raising=False)
    again, failures = commands.run_configs([config], out, jobs=1, fresh=False, progress=False)
    assert again[0]["cell_id"] == config.cell_id and failures == {}
    monkeypatch.undo()
    # σ = 0: the scripted controller always succeeds, nothing separates safe from unsafe
    monkeypatch.setattr("mortar_bench.mortar.collect.find_noise", lambda *a, **k: (0.0, []))
    failed = run_cell(CellConfig("mujoco", "point_reach", "scripted", "standard", methods=("none", "mortar"),
                                 profile="smoke"), Cache(tmp_path / "other"))
    assert failed.status == "failed" and "every training trajectory satisfies" in failed.reason
    assert json.loads(json.dumps(failed.to_json()))["reason"] == failed.reason


def test_mortar_plus_chooses_its_settings_on_validation_seeds_only(cache_dir):
    config = CellConfig("mujoco", "point_reach", "scripted", "strict", methods=("none", "mortar", "mortar+"),
                        profile="smoke")
    result = run_cell(config, Cache(cache_dir))
    assert result.status == "done"
    tuned = result.pipeline["bim_settings"]
    from mortar_bench.harness.cell import BIM_CANDIDATES, EVAL_SEED_OFFSET, VALIDATION_SEED_OFFSET

    assert [{k: t[k] for k in ("epsilon", "iterations")} for t in tuned["validation"]] == list(BIM_CANDIDATES)
    best = max(t["success_rate"] for t in tuned["validation"])
    first_best = next(t for t in tuned["validation"] if t["success_rate"] == best)
    assert tuned["chosen"] == {"epsilon": first_best["epsilon"], "iterations": first_best["iterations"]}
    assert tuned["seeds"] == [VALIDATION_SEED_OFFSET, TINY.validation]  # disjoint from the evaluation seeds
    assert result.pipeline["eval_seeds"][0] == EVAL_SEED_OFFSET
    assert len(result.methods["mortar+"]["robustness"]) == TINY.episodes


def test_mortar_plus_is_run_again_when_its_tuned_settings_change(cache_dir, monkeypatch):
    """A stored mortar+ made with other chosen settings (an older candidate set, say) is stale:
    extending the cell runs mortar+ again and keeps the rest."""
    config = CellConfig("mujoco", "point_reach", "scripted", "strict", methods=("none", "mortar", "mortar+"),
                        profile="smoke")
    stored = json.loads(json.dumps(run_cell(config, Cache(cache_dir)).to_json()))
    chosen = stored["pipeline"]["bim_settings"]["chosen"]
    stored["pipeline"]["bim_settings"]["chosen"] = {"epsilon": chosen["epsilon"] + 1.0, "iterations": 7}
    items = _evaluated(monkeypatch)
    result = run_cell(config, Cache(cache_dir), earlier=stored)
    assert {m for m, _ in items} == {"mortar+"}
    assert result.methods["mortar"]["robustness_all_specs"] == stored["methods"]["mortar"]["robustness_all_specs"]
    assert result.pipeline["bim_settings"]["chosen"] == chosen
    assert [e["methods"] for e in result.to_json()["extensions"]] == [["mortar+"]]


def test_run_keeps_a_finished_cell_whose_extension_fails(cells, tmp_path, monkeypatch):
    """`run` asked for one more method whose pipeline fails: the command reports the failure
    (exit 1) and the cell file keeps its finished methods, noting the failure."""
    import shutil

    from mortar_bench import harness
    from mortar_bench.commands import harness as commands
    from mortar_bench.harness.results import cell_path

    _, out = cells
    shutil.copytree(out, tmp_path / "cells")
    config = CellConfig("mujoco", "point_reach", "scripted", "standard", methods=("none", "safeexp", "mortar", "mortar-cf"),
                        profile="smoke")
    before = read_cell(cell_path(out, config))
    monkeypatch.setattr(harness, "run_cell", lambda config, *a: CellResult(config, "failed", "degenerate branches"))
    stored, failures = commands.run_configs([config], tmp_path / "cells", jobs=1, fresh=False, progress=False)
    assert failures == {config.cell_id: "degenerate branches"}
    assert stored[0]["status"] == "done" and stored[0]["methods"] == before["methods"]
    assert stored[0]["failed_extensions"][0]["methods"] == ["mortar-cf"]
    assert read_cell(cell_path(tmp_path / "cells", config)) == stored[0]


def test_a_cell_tuned_among_other_candidates_is_not_covered(cache_dir, tmp_path):
    """A stored mortar+ whose settings were chosen among an older candidate set does not count as
    done: `run` extends the cell, tuning again among today's candidates."""
    from mortar_bench.commands import harness as commands
    from mortar_bench.harness.cell import BIM_CANDIDATES
    from mortar_bench.harness.results import cell_path, covers, read_cell

    config = CellConfig("mujoco", "point_reach", "scripted", "strict", methods=("none", "mortar", "mortar+"),
                        profile="smoke")
    out = tmp_path / "cells"
    commands.run_configs([config], out, jobs=1, fresh=False, progress=False, cache_dir=cache_dir)
    stored = read_cell(cell_path(out, config))
    assert covers(stored, config)
    stored["pipeline"]["bim_settings"]["validation"] = stored["pipeline"]["bim_settings"]["validation"][:-1]
    cell_path(out, config).write_text(json.dumps(stored))
    assert not covers(read_cell(cell_path(out, config)), config)
    assert covers(read_cell(cell_path(out, config)), replace(config, methods=("none", "mortar")))
    commands.run_configs([config], out, jobs=1, fresh=False, progress=False, cache_dir=cache_dir)
    again = read_cell(cell_path(out, config))
    assert len(again["pipeline"]["bim_settings"]["validation"]) == len(BIM_CANDIDATES) and covers(again, config)
    assert len(again["extensions"]) == 1


def test_mortar_plus_may_choose_not_to_repair():
    from mortar_bench.repairers import Artefacts, NoRepair, make_repairer

    off = make_repairer("mortar+", Artefacts(predictor=object(), bim_settings={"epsilon": 0.0, "iterations": 0}))
    assert isinstance(off, NoRepair)


def _evaluated(monkeypatch):
    """Record the (method, seed) items the cell evaluates."""
    from mortar_bench.harness import cell as cell_module

    items, evaluate = [], cell_module._evaluate
    monkeypatch.setattr(cell_module, "_evaluate", lambda job, todo, *a: items.extend(todo) or evaluate(job, todo, *a))
    return items


def test_a_finished_cell_asked_for_more_methods_runs_only_those(cells, cache_dir, monkeypatch):
    (_, _, stored), = cells[0][:1]
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "standard", methods=("none", "mortar", "sham"),
                        profile="smoke")
    result = run_cell(config, Cache(cache_dir), earlier=stored)
    assert {m for m, _ in items} == {"sham"}  # the original episodes come from the cache, the rest from the file
    assert list(result.methods) == ["none", "safeexp", "mortar", "sham"] == list(result.config.methods)
    for m in ("none", "safeexp", "mortar"):
        assert result.methods[m]["robustness_all_specs"] == stored["methods"][m]["robustness_all_specs"]
    data = result.to_json()
    assert data["code_digest"] == stored["code_digest"] and data["machine"] == stored["machine"]
    assert [e["methods"] for e in data["extensions"]] == [["sham"]] and data["extensions"][0]["code_digest"]
    assert "remade" not in data
    assert data["seconds"] > stored["seconds"]


def _not_replaying(stored: dict, change: str) -> dict:
    earlier = json.loads(json.dumps(stored))
    if change == "original episodes":
        earlier["methods"]["none"]["robustness_all_specs"]["standard"][0] += 1e-9
    elif change == "predictor":
        earlier["pipeline"]["predictor"]["psi_max"] += 1e-9
    else:
        earlier["pipeline"]["safety_layer"]["test_r2_constraint_change"] += 1e-9
    return earlier


WHY = {"original episodes": "original policy's episodes do not come out", "predictor": "predictor comes out otherwise",
       "safety layer": "safety layer comes out otherwise"}


@pytest.mark.parametrize("change, stale", [("original episodes", ("none", "safeexp", "mortar")),
                                           ("predictor", ("mortar",)), ("safety layer", ("safeexp",))])
def test_a_stored_method_whose_pipeline_does_not_replay_is_measured_anew_and_the_rest_kept(
        cells, cache_dir, tmp_path, monkeypatch, change, stale):
    """Only what uses the model that came out otherwise is stale (the original episodes:
    everything); the file says what it replaced and why, and keeps that through a later
    extension."""
    (_, _, stored), = cells[0][:1]
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "standard", methods=("none", "safeexp", "mortar", "sham"),
                        profile="smoke")
    result = run_cell(config, Cache(cache_dir), earlier=_not_replaying(stored, change))
    assert {m for m, _ in items} == {*stale, "sham"} - {"none"}
    assert list(result.methods) == ["none", "safeexp", "mortar", "sham"]
    for m in {"safeexp", "mortar"} - set(stale):
        assert result.methods[m] == stored["methods"][m]
    data = result.to_json()
    assert [e["methods"] for e in data["extensions"]] == ([] if "none" in stale else [sorted({*stale, "sham"})])
    (remade,) = data["remade"]
    assert WHY[change] in remade["because"] and remade["code_digest"] == stored["code_digest"]
    assert remade["success_rate"] == {m: stored["methods"][m]["success_rate"] for m in stale}
    extended = run_cell(replace(config, methods=("none", "safeexp", "mortar", "sham", "nm3")), Cache(cache_dir),
                        earlier=read_cell(write_cell(tmp_path, result)))
    assert list(extended.to_json()["extensions"][-1]["methods"]) == ["nm3"]
    assert extended.to_json()["remade"] == data["remade"]


@pytest.mark.parametrize("change, requested, dropped", [("original episodes", ("none", "mortar", "sham"), "safeexp"),
                                                     ("predictor", ("none", "safeexp", "sham"), "mortar")])
def test_a_cell_that_does_not_replay_is_not_measured_anew_without_its_stale_methods(cells, cache_dir, tmp_path,
                                                                                  monkeypatch, change, requested,
                                                                                  dropped):
    """Measuring it anew with the requested methods alone would drop a stale one: the run
    fails with the reason and the remedy, evaluates nothing, and the file keeps every method."""
    (_, _, stored), = cells[0][:1]
    earlier = _not_replaying(stored, change)
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "standard", methods=requested, profile="smoke")
    result = run_cell(config, Cache(cache_dir), earlier=earlier)
    assert result.status == "failed" and items == []
    assert WHY[change] in result.reason and f"would drop {dropped};" in result.reason
    assert f"--methods {','.join(requested)},{dropped}" in result.reason
    kept = read_cell(write_cell(tmp_path, result, earlier))
    assert kept["methods"] == earlier["methods"] and kept["failed_extensions"][0]["methods"] == ["sham"]


def test_a_model_the_requested_methods_do_not_use_is_not_refitted_and_its_users_are_kept(cells, cache_dir,
                                                                                         monkeypatch):
    """The stored SafeExp result stays with the stored safety layer it was measured with."""
    (_, _, stored), = cells[0][:1]
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "standard", methods=("none", "mortar", "sham"),
                        profile="smoke")
    result = run_cell(config, Cache(cache_dir), earlier=_not_replaying(stored, "safety layer"))
    assert {m for m, _ in items} == {"sham"} and result.methods["safeexp"] == stored["methods"]["safeexp"]
    assert result.pipeline["safety_layer"] == _not_replaying(stored, "safety layer")["pipeline"]["safety_layer"]
    assert "remade" not in result.to_json()


def test_mortar_cf_fits_on_branches_of_the_policys_own_episodes_and_extends_a_finished_cell(cells, cache_dir,
                                                                                           monkeypatch):
    from mortar_bench.harness.cell import BRANCH_PLAN, VALIDATION_SEED_OFFSET, eval_seeds
    from mortar_bench.mortar.dataset import Dataset

    stored = cells[0][1][2]  # the strict cell: the scripted controller meets the standard spec on every branch
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "strict", methods=("none", "mortar-cf", "mortar-cf+"),
                        profile="smoke")
    result = run_cell(config, Cache(cache_dir), earlier=stored)
    assert result.status == "done" and list(result.methods) == ["none", "safeexp", "mortar", "mortar-cf", "mortar-cf+"]
    # mortar-cf+ chose between mortar-cf and no repair on validation seeds, then ran on the evaluation seeds
    gate = result.pipeline["cf_settings"]
    validation = [s for m, s in items if m == "mortar-cf+" and s >= VALIDATION_SEED_OFFSET]
    assert gate["seeds"] == [VALIDATION_SEED_OFFSET, TINY.validation] and len(validation) == 2 * TINY.validation
    assert {s for m, s in items if m == "mortar-cf"} == set(eval_seeds(0, TINY.episodes))
    twin = "none" if gate["chosen"]["iterations"] == 0 else "mortar-cf"
    assert result.methods["mortar-cf+"]["robustness"] == result.methods[twin]["robustness"]
    branch = result.pipeline["branch_predictor"]
    assert branch["file"] != result.pipeline["predictor"]["file"] and branch["plan"] == BRANCH_PLAN
    data = Dataset.load(cache_dir / "branches" / branch["dataset"])
    # every base episode and its branches form one group, kept on one side of the split
    assert len(set(data.meta["groups"])) == TINY.branch_episodes < branch["dataset_trajectories"] == data.n_trajectories
    assert data.meta["branches"] == {"points": 4, "actions": 4, "hold_s": 0.25} and data.meta["sigma"] == 1.0
    assert 0 < branch["branch_labels"]["branches"] and result.methods["mortar-cf"]["repair_rate"] > 0


def test_mortar_select_runs_the_repairer_its_validation_seeds_chose(cells, unvalidated_cache, monkeypatch):
    from mortar_bench.harness.cell import SELECT_CANDIDATES, VALIDATION_SEED_OFFSET

    stored = cells[0][1][2]
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "strict",
                        methods=("none", "mortar", "mortar-cf", "mortar-select"), profile="smoke")
    result = run_cell(config, Cache(unvalidated_cache), earlier=stored)
    assert result.status == "done"
    select = result.pipeline["select_settings"]
    assert [t["method"] for t in select["validation"]] == ["none", "mortar", "mortar-cf"] == \
        [c["method"] for c in SELECT_CANDIDATES]
    validation = [s for m, s in items if m == "mortar-select"]
    assert len(validation) == 3 * TINY.validation + TINY.episodes
    assert sum(s >= VALIDATION_SEED_OFFSET for s in validation) == 3 * TINY.validation
    best = max(t["success_rate"] for t in select["validation"])
    assert select["chosen"]["method"] == next(t["method"] for t in select["validation"] if t["success_rate"] == best)
    twin = select["chosen"]["method"]
    assert result.methods["mortar-select"]["robustness"] == result.methods[twin]["robustness"]


@pytest.mark.parametrize("fault", ["none", "action-noise"])
def test_a_cell_without_the_noisy_models_searches_no_noise_unless_its_fault_needs_the_sigma(cells, cache_dir,
                                                                                             monkeypatch, fault):
    """mortar-cf fits on branches of the policy's own episodes: under fault none its cell makes
    neither the noise search nor the noisy dataset; action-noise still takes its σ from them."""
    from mortar_bench.harness import cell as cell_module

    called = []
    for name in ("noise_level", "dataset_for"):
        real = getattr(cell_module, name)
        monkeypatch.setattr(cell_module, name, lambda *a, _real=real, _name=name, **k: called.append(_name) or _real(*a, **k))
    config = CellConfig("mujoco", "point_reach", "scripted", "strict", fault=fault, methods=("none", "mortar-cf"),
                        profile="smoke")
    result = run_cell(config, Cache(cache_dir))
    assert result.status == "done" and list(result.methods) == ["none", "mortar-cf"]
    if fault == "none":
        assert called == [] and "sigma" not in result.pipeline and "dataset" not in result.pipeline
    else:
        assert called == ["noise_level", "dataset_for"]
        assert result.fault.params == (("correlation", 0.25), ("sigma", result.pipeline["sigma"]))
    assert result.pipeline["policy_id"] and "branch_predictor" in result.pipeline


@pytest.mark.parametrize("wall, cpu, expected", [
    (1661.0, 0.001, True),  # the run paused with SIGSTOP for half an hour
    (1.2, 0.0003, True),    # ... for a second
    (0.105, 0.0004, False),  # a cgroup quota or the scheduler held it back for a period: contention
    (0.49, 0.48, False),    # a long optimiser search computes throughout
    (2.4, 1.3, False),      # a search of 1.3 s on a machine shared by three busy processes
])
def test_a_stall_is_a_step_spent_mostly_and_long_off_the_cpu(wall, cpu, expected):
    from mortar_bench.harness.cell import stalled

    assert stalled(wall, cpu) is expected


def test_steps_the_process_spent_off_the_cpu_are_left_out_of_the_times_and_counted(monkeypatch):
    """A policy that sleeps on one step (off the CPU, as a paused run is) and busy-waits on
    another (a slow computation): the first is a stall, left out of every statistic; the
    second is the method's cost and stays in the mean."""
    import time

    import mortar_bench.policies as policies
    from mortar_bench.harness.cell import _Evaluation, _method_result
    from mortar_bench.harness.faults import Fault

    make = policies.make_policy

    class Hiccup:
        def __init__(self, inner):
            self.inner, self.calls = inner, 0

        def __call__(self, obs):
            self.calls += 1  # the first call is the harness's untimed warm-up: steps 2 and 4 follow
            if self.calls == 4:
                time.sleep(1.2)
            if self.calls == 6:
                end = time.process_time() + 0.1
                while time.process_time() < end:
                    pass
            return self.inner(obs)

    monkeypatch.setattr(policies, "make_policy", lambda *a, **k: Hiccup(make(*a, **k)))
    job = _Evaluation("mujoco", "point_reach", "scripted", Fault.parse("none"), predictor=None, safety_layer=None)
    (row,) = job((("none", 0),))
    # a busy machine may stall other steps too (the test shares two cores with other work)
    lost = np.isnan(row["policy_seconds"])
    assert lost[2] and np.isnan(row["repair_seconds"][2]) and np.isnan(row["step_seconds"][2])
    assert row["stalled_steps"] == lost.sum() < row["steps"] / 10
    assert row["policy_seconds"][4] >= 0.1
    stats = _method_result([row], "standard", None)["policy_time"]
    kept = row["policy_seconds"][~lost].astype(np.float64) * 1e6
    assert stats["stalled_steps"] == lost.sum() and stats["mean_us"] == pytest.approx(kept.mean())
    assert stats["quantiles_us"][-1] == pytest.approx(kept.max(), rel=1e-6) and stats["mean_us"] > 0.1e6 / row["steps"]


def test_times_from_episodes_cached_before_stalls_were_detected_do_not_claim_none():
    from mortar_bench.harness.cell import _method_result

    row = {"robustness": {"standard": 1.0}, "sim_error": None, "steps": 2, "repairs": 0,
           **{f"{part}_seconds": np.array([1e-4, 2e-4], np.float32) for part in ("policy", "repair", "step")}}
    assert "stalled_steps" not in _method_result([row], "standard", None)["policy_time"]
    assert _method_result([{**row, "stalled_steps": 0}], "standard", None)["policy_time"]["stalled_steps"] == 0


def test_a_cell_records_how_far_each_method_moved_the_actions_it_repaired(monkeypatch):
    """A repairer that moves one dimension by 0.05 on every other step: the mean shift over
    the repaired steps is 0.05, whatever the steps it left alone; no repair, no shift."""
    import time

    from mortar_bench import repairers
    from mortar_bench.harness.cell import _Evaluation, _method_result
    from mortar_bench.harness.faults import Fault

    class EveryOther:
        calls = 0

        def repair(self, obs, action):
            EveryOther.calls += 1
            start, out = time.perf_counter(), np.asarray(action, float).copy()
            repaired = EveryOther.calls % 2 == 0
            if repaired:
                out[0] += 0.05 if out[0] < 0.9 else -0.05
            return out, {"repaired": repaired, "psi_before": -0.1, "psi_after": 0.0, "model_evals": 1,
                         "seconds": time.perf_counter() - start}

    monkeypatch.setattr(repairers, "_registered", dict(repairers._registered))
    repairers.register_repairer("every-other", lambda artefacts: EveryOther(), needs=())
    job = _Evaluation("mujoco", "point_reach", "scripted", Fault.parse("none"), predictor=None, safety_layer=None)
    rows = job((("every-other", 0), ("none", 0)))
    moved = _method_result(rows[:1], "standard", None)
    assert 0.4 < moved["repair_rate"] < 0.6 and moved["mean_action_shift"] == pytest.approx(0.05)
    assert math.isnan(_method_result(rows[1:], "standard", None)["mean_action_shift"])


def test_what_a_repairers_first_call_alone_pays_is_not_timed_as_a_step(monkeypatch):
    """A repairer whose first call costs 0.3 s (numba compiling MORTAR's kernel costs 1-3 s):
    the harness makes that call before the timed episodes, so no step's repair time holds it."""
    import time

    from mortar_bench import repairers
    from mortar_bench.harness.cell import _Evaluation
    from mortar_bench.harness.faults import Fault

    class CompilesFirst:
        calls = 0

        def repair(self, obs, action):
            CompilesFirst.calls += 1
            start = time.perf_counter()
            if CompilesFirst.calls == 1:
                end = time.process_time() + 0.3
                while time.process_time() < end:
                    pass
            return np.asarray(action, float), {"repaired": False, "psi_before": 1.0, "psi_after": 1.0,
                                               "model_evals": 0, "seconds": time.perf_counter() - start}

    monkeypatch.setattr(repairers, "_registered", dict(repairers._registered))
    repairers.register_repairer("compiles-first", lambda artefacts: CompilesFirst(), needs=())
    job = _Evaluation("mujoco", "point_reach", "scripted", Fault.parse("none"), predictor=None, safety_layer=None)
    (row,) = job((("compiles-first", 0),))
    assert CompilesFirst.calls == row["steps"] + 1
    assert np.nanmax(row["repair_seconds"]) < 0.1


def test_a_cell_records_the_thread_pools_its_steps_were_timed_with():
    """One thread where the harness times (map_chunks pins it, as a pool worker is pinned); the
    record follows the process's real setting, and episodes cached without it claim nothing."""
    import torch

    from mortar_bench.harness.cell import _Evaluation, _method_result
    from mortar_bench.harness.faults import Fault
    from mortar_bench.parallel import map_chunks

    job = _Evaluation("mujoco", "point_reach", "scripted", Fault.parse("none"), predictor=None, safety_layer=None)
    (pinned,) = map_chunks(job, [("none", 0)], jobs=1)
    assert pinned["timed_threads"] == 1
    before = torch.get_num_threads()
    torch.set_num_threads(3)
    try:
        (loose,) = job((("none", 0),))
    finally:
        torch.set_num_threads(before)
    assert loose["timed_threads"] == 3
    assert _method_result([pinned, loose], "standard", None)["timed_threads"] == 3
    cached = {k: v for k, v in pinned.items() if k != "timed_threads"}
    assert "timed_threads" not in _method_result([pinned, cached], "standard", None)


def test_mortar_sign_repairs_with_its_own_fit_of_the_same_noisy_dataset(cells, cache_dir, monkeypatch):
    from mortar_bench.harness.cell import SIGN_FIT
    from mortar_bench.mortar import TrainedPredictor

    (_, _, stored), = cells[0][:1]
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "standard",
                        methods=("none", "safeexp", "mortar", "mortar-sign"), profile="smoke")
    cache = Cache(cache_dir)
    result = run_cell(config, cache, earlier=stored)
    assert result.status == "done" and {m for m, _ in items} == {"mortar-sign"}
    sign, paper = result.pipeline["sign_predictor"], result.pipeline["predictor"]
    assert sign["recipe"] == SIGN_FIT and sign["psi_max"] == 1.0 and sign["file"] != paper["file"]
    assert paper == stored["pipeline"]["predictor"]  # the paper's M is untouched
    meta = TrainedPredictor.load(cache.folder / "predictor" / sign["file"]).meta
    assert (meta["target"], meta["obs_scaling"], meta["task"]) == ("sign", "rank", "point_reach")
    assert len(result.methods["mortar-sign"]["robustness"]) == TINY.episodes


@pytest.mark.parametrize("method, kind, candidates, second", [
    ("mortar-select-sign", "sign_select_settings", "SIGN_SELECT_CANDIDATES", "mortar-sign"),
    ("mortar-select-nm", "nm_select_settings", "NM_SELECT_CANDIDATES", "nm100")])
def test_a_selecting_variant_validates_its_candidates_and_runs_its_choice(cells, unvalidated_cache, monkeypatch,
                                                                          method, kind, candidates, second):
    from mortar_bench.harness import cell as cell_module
    from mortar_bench.harness.cell import VALIDATION_SEED_OFFSET

    (_, _, stored), = cells[0][:1]
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "standard",
                        methods=("none", "safeexp", "mortar", second, method), profile="smoke")
    result = run_cell(config, Cache(unvalidated_cache), earlier=stored)
    assert result.status == "done" and "branch_predictor" not in result.pipeline  # no branches to collect
    select = result.pipeline[kind]
    assert [t["method"] for t in select["validation"]] == ["none", "mortar", second] == \
        [c["method"] for c in getattr(cell_module, candidates)]
    validation = [s for m, s in items if m == method]
    assert sum(s >= VALIDATION_SEED_OFFSET for s in validation) == 3 * TINY.validation
    assert len(validation) == 3 * TINY.validation + TINY.episodes
    best = max(t["success_rate"] for t in select["validation"])
    twin = next(t["method"] for t in select["validation"] if t["success_rate"] == best)
    assert select["chosen"]["method"] == twin
    assert result.methods[method]["robustness"] == result.methods[twin]["robustness"]


def test_mortar_select_union_validates_only_what_the_other_selectors_left(cells, unvalidated_cache, monkeypatch):
    """mortar-select-union's candidates are mortar-select-nm's and mortar-cf: beside
    mortar-select-nm it measures mortar-cf's validation episodes alone, scores the shared
    candidates as mortar-select-nm did, and runs the best of the four (the first of equals)."""
    from mortar_bench.harness.cell import UNION_SELECT_CANDIDATES, VALIDATION_SEED_OFFSET

    stored = cells[0][1][2]
    nm = run_cell(CellConfig("mujoco", "point_reach", "scripted", "strict",
                             methods=("none", "mortar", "nm100", "mortar-select-nm"), profile="smoke"),
                  Cache(unvalidated_cache), earlier=stored)
    items = _evaluated(monkeypatch)
    config = CellConfig("mujoco", "point_reach", "scripted", "strict",
                        methods=("none", "mortar", "nm100", "mortar-cf", "mortar-select-union"), profile="smoke")
    result = run_cell(config, Cache(unvalidated_cache), earlier=read_cell(write_cell(unvalidated_cache.parent / "cells", nm)))
    assert nm.status == result.status == "done"
    union = result.pipeline["union_select_settings"]
    assert [t["method"] for t in union["validation"]] == ["none", "mortar", "mortar-cf", "nm100"] == \
        [c["method"] for c in UNION_SELECT_CANDIDATES]
    validated = [s for m, s in items if m == "mortar-select-union" and s >= VALIDATION_SEED_OFFSET]
    assert len(validated) == TINY.validation  # mortar-cf's; the other three were measured for mortar-select-nm
    shared = {t["method"]: t["success_rate"] for t in nm.pipeline["nm_select_settings"]["validation"]}
    assert {t["method"]: t["success_rate"] for t in union["validation"] if t["method"] in shared} == shared
    best = max(t["success_rate"] for t in union["validation"])
    twin = next(t["method"] for t in union["validation"] if t["success_rate"] == best)
    assert union["chosen"]["method"] == twin
    assert result.methods["mortar-select-union"]["robustness"] == result.methods[twin]["robustness"]


def test_the_selectors_choose_among_the_rest_when_the_branch_predictor_cannot_be_fitted(cells, unvalidated_cache,
                                                                                         monkeypatch):
    """A policy that never fails without a fault leaves its counterfactual branches one class
    (PyBullet point_reach PPO standard): mortar-select and mortar-select-union then choose among
    their other candidates, listing mortar-cf with why it was not tried, and the finished cell
    counts as covered; a cell that asks for mortar-cf itself fails, saying to leave it out."""
    from mortar_bench.harness import cell as cell_module
    from mortar_bench.harness.cell import CellError
    from mortar_bench.harness.results import covers

    why = "branch predictor: every training trajectory satisfies the strict spec: raise the noise (--noise)"
    real = cell_module.predictor_for

    def one_class(*args, **kwargs):
        if "branch predictor" in args:
            raise CellError(why)
        return real(*args, **kwargs)

    monkeypatch.setattr(cell_module, "predictor_for", one_class)
    stored = cells[0][1][2]
    config = CellConfig("mujoco", "point_reach", "scripted", "strict",
                        methods=("none", "mortar", "nm100", "mortar-select", "mortar-select-union"), profile="smoke")
    result = run_cell(config, Cache(unvalidated_cache), earlier=stored)
    assert result.status == "done" and "branch_predictor" not in result.pipeline
    assert result.pipeline["unavailable"] == {"branch_predictor": why}
    for kind, method, rest in (("select_settings", "mortar-select", ["none", "mortar"]),
                               ("union_select_settings", "mortar-select-union", ["none", "mortar", "nm100"])):
        tried = result.pipeline[kind]["validation"]
        assert [t["method"] for t in tried] == [c["method"] for c in cell_module.TUNED[kind][1]]
        cf = next(t for t in tried if t["method"] == "mortar-cf")
        assert cf == {"method": "mortar-cf", "success_rate": None, "unavailable": why}
        best = max(t["success_rate"] for t in tried if t["method"] in rest)
        twin = next(t["method"] for t in tried if t["method"] in rest and t["success_rate"] == best)
        assert result.pipeline[kind]["chosen"] == {"method": twin}
        assert result.methods[method]["robustness"] == result.methods[twin]["robustness"]
    assert covers(read_cell(write_cell(unvalidated_cache.parent / "cells", result)), config)
    direct = run_cell(replace(config, methods=(*config.methods, "mortar-cf")), Cache(unvalidated_cache), earlier=stored)
    assert direct.status == "failed" and direct.reason.startswith(why)
    assert "mortar-cf repairs with it: leave it out of --methods" in direct.reason
