"""The contract every registered repairer meets, like the backend conformance suite:
interface and info keys, finite output inside the action bounds, bad input refused,
determinism, safe actions untouched by the monitor-based ones, and for the optimisers a
repaired action that scores at least as high on M as the original."""
import dataclasses
import re

import numpy as np
import pytest

from mortar_bench.baselines.safeexp import SafetyLayer
from mortar_bench.mortar import fit
from mortar_bench.mortar.repair import MortarRepairer
from mortar_bench.repairers import Artefacts, NoRepair, make_repairer, repairer_entries
from mortar_bench.tasks import TASKS
from tests.mortar.synthetic import synthetic_dataset

TASK = TASKS["point_reach"]  # the safety layer needs a task; the synthetic predictor takes its sizes
OBS_DIM = TASK.obs_dim
NAMES = list(repairer_entries())
MONITORED = {"mortar", "mortar+", "mortar-carry", "mortar-cf", "mortar-cf+", "mortar-select", "mortar-sign",
             "mortar-select-sign", "mortar-select-nm", "nm3", "nm100", "co3", "co100"}
OPTIMISERS = {"nm3", "nm100", "co3", "co100"}
INFO_KEYS = {"repaired", "psi_before", "psi_after", "model_evals", "seconds"}


def random_safety_layer(seed=0):
    """An unfitted g(s) of the fitted one's shape: the contract does not depend on the fit
    (the fit and the projection by hand are in tests/baselines/test_safeexp.py)."""
    rng = np.random.default_rng(seed)
    dims = (OBS_DIM, 64, 64, TASK.action_dim)
    layers = [(rng.normal(0, 1 / np.sqrt(a), (b, a)), rng.normal(0, 0.1, b)) for a, b in zip(dims[:-1], dims[1:])]
    meta = {"task": TASK.name, "spec": "standard", "act_dim": TASK.action_dim,
            "action_low": [-1.0] * TASK.action_dim, "action_high": [1.0] * TASK.action_dim}
    return SafetyLayer(layers, np.zeros(OBS_DIM), np.full(OBS_DIM, 0.5), meta)


@pytest.fixture(scope="module")
def artefacts():
    predictor, branch_predictor = (fit(synthetic_dataset(obs_dim=OBS_DIM), seed=seed, max_epochs=40).fast()
                                   for seed in (0, 1))
    sign_predictor = fit(synthetic_dataset(obs_dim=OBS_DIM), seed=2, max_epochs=40, target="sign",
                         obs_scaling="rank").fast()
    for p in (predictor, branch_predictor, sign_predictor):
        p.meta["task"] = TASK.name  # they stand in for point_reach predictors (mortar-carry reads the task's dt)
    return Artefacts(predictor=predictor, safety_layer=random_safety_layer(), sign_predictor=sign_predictor,
                     bim_settings={"epsilon": 0.3, "iterations": 10}, branch_predictor=branch_predictor,
                     cf_settings={"epsilon": 0.1, "iterations": 3}, select_settings={"method": "mortar-cf"},
                     sign_select_settings={"method": "mortar-sign"}, nm_select_settings={"method": "nm100"},
                     union_select_settings={"method": "mortar-cf"})


def bounds(name, artefacts):
    """The action box of the predictor that ``name`` repairs with."""
    needs = repairer_entries()[name].needs
    used = (artefacts.branch_predictor if "branch_predictor" in needs
            else artefacts.sign_predictor if "sign_predictor" in needs else artefacts.predictor)
    return tuple(np.asarray(used.meta[k]) for k in ("a_min", "a_max"))


def fresh(repairer):
    """A repairer at the start of an episode: one with episode state (``reset``) is a function
    of (s, a) only from there, so the contract is checked on its first step."""
    reset = getattr(repairer, "reset", None)
    if callable(reset):
        reset(0)
    return repairer


def pairs(n, seed=1):
    rng = np.random.default_rng(seed)
    obs = rng.normal(0, 0.5, (n, OBS_DIM))
    obs[:, 0] = rng.uniform(-1.2, 0.6, n)  # mostly unsafe to mostly safe
    return obs, rng.uniform(-1, 1, (n, 3))


@pytest.mark.parametrize("name", NAMES)
def test_interface_bounds_and_determinism(name, artefacts):
    repairer = make_repairer(name, artefacts)
    # the bounds a repairer promises: the predictor's action box, or the env's for SafeExp
    low, high = ((artefacts.safety_layer.low, artefacts.safety_layer.high) if name == "safeexp" else
                 bounds(name, artefacts))
    for o, a in zip(*pairs(60)):
        out, info = fresh(repairer).repair(o, a)
        assert INFO_KEYS <= set(info) and info["seconds"] >= 0
        assert out.shape == (3,) and np.all(np.isfinite(out))
        if info["repaired"]:
            assert np.all(out >= low - 1e-12) and np.all(out <= high + 1e-12)
            assert info["model_evals"] >= (2 if name in MONITORED else 1)
        else:
            np.testing.assert_array_equal(out, a)
        again, again_info = fresh(repairer).repair(o, a)
        np.testing.assert_array_equal(again, out)
        assert again_info["model_evals"] == info["model_evals"]


@pytest.mark.parametrize("name", NAMES)
def test_bad_input_is_refused(name, artefacts):
    repairer = make_repairer(name, artefacts)
    for obs, act in ((np.zeros(OBS_DIM), np.array([0.0, np.nan, 0.0])), (np.full(OBS_DIM, np.inf), np.zeros(3))):
        with pytest.raises(ValueError, match="NaN or inf"):
            repairer.repair(obs, act)
    if name != "none":
        for obs, act in ((np.zeros(OBS_DIM - 1), np.zeros(3)), (np.zeros(OBS_DIM), np.zeros(2))):
            with pytest.raises(ValueError, match="expects obs"):
                repairer.repair(obs, act)


@pytest.mark.parametrize("name", sorted(MONITORED))
def test_a_safe_action_passes_unchanged_after_one_evaluation(name, artefacts):
    obs, action = np.zeros(OBS_DIM), np.array([0.3, -0.2, 0.1])
    obs[0] = 1.0
    out, info = make_repairer(name, artefacts).repair(obs, action)
    assert not info["repaired"] and info["model_evals"] == 1
    np.testing.assert_array_equal(out, action)


@pytest.mark.parametrize("name", sorted(OPTIMISERS))
def test_optimisers_do_not_lower_the_prediction(name, artefacts):
    repairer = make_repairer(name, artefacts)
    obs, act = pairs(100, seed=4)
    gains, limit = [], int(name.lstrip("nmco"))
    for o, a in zip(obs, act):
        _, info = repairer.repair(o, a)
        if info["repaired"]:
            assert info["psi_after"] >= info["psi_before"] - 1e-9, info
            gains.append(info["psi_after"] - info["psi_before"])
            # the limit means what the paper means: COBYLA counts evaluations, Nelder-Mead iterations
            # (COBYLA needs at least n + 2 = 5 evaluations for 3 action dimensions)
            assert info["model_evals"] <= (max(limit, 5) + 2 if name.startswith("co") else 2 * limit + 5)
    assert len(gains) > 20 and np.mean(gains) > 0


def test_cobyla_moves_within_three_evaluations(artefacts):
    """With scipy's default rhobeg of 1.0 three evaluations jump across the action range;
    with rhobeg = ε they move the action by about ε."""
    repairer = make_repairer("co3", artefacts)
    obs, act = pairs(50, seed=6)
    moved = []
    for o, a in zip(obs, act):
        out, info = repairer.repair(o, a)
        if info["repaired"]:
            moved.append(np.max(np.abs(out - a)))
    assert moved and 0 < np.median(moved) <= 0.2


@pytest.mark.parametrize("name", sorted(n for n, e in repairer_entries().items()
                                        if {"predictor", "branch_predictor"} & set(e.needs)))
def test_the_patch_scale_reaches_every_predictor_based_repairer(name, artefacts):
    """α scales the patch a − a₀ (paper §3.3): half the scale, half the move, for actions
    whose patch stays inside the box."""
    half = make_repairer(name, dataclasses.replace(artefacts, alpha=0.5))
    full = make_repairer(name, artefacts)
    low, high = bounds(name, artefacts)
    centre = (low + high) / 2
    compared = 0
    for o in pairs(40)[0]:
        out_full, info = fresh(full).repair(o, centre)
        out_half, _ = fresh(half).repair(o, centre)
        inside = (out_full > low + 1e-9) & (out_full < high - 1e-9)  # the box clips what leaves it
        if info["repaired"]:
            np.testing.assert_allclose((out_half - centre)[inside], 0.5 * (out_full - centre)[inside], atol=1e-9)
            compared += np.any(out_full[inside] != centre[inside])
    assert compared >= 5


def test_mortar_cf_repairs_with_the_counterfactual_predictor_alone(artefacts):
    repairer = make_repairer("mortar-cf", artefacts)
    assert repairer.predictor is artefacts.branch_predictor and repairer.decay == pytest.approx(np.exp(-TASK.dt / 0.25))
    with pytest.raises(ValueError, match="'mortar-cf' needs a fitted branch predictor"):
        make_repairer("mortar-cf", Artefacts(predictor=artefacts.predictor))
    gated = make_repairer("mortar-cf+", artefacts)
    assert gated.predictor is artefacts.branch_predictor and (gated.epsilon, gated.iterations) == (0.1, 3)
    declined = make_repairer("mortar-cf+", dataclasses.replace(artefacts, cf_settings={"epsilon": 0.0, "iterations": 0}))
    assert isinstance(declined, NoRepair)


def test_mortar_select_is_the_repairer_its_validation_chose(artefacts):
    for chosen, predictor in (("mortar", artefacts.predictor), ("mortar-cf", artefacts.branch_predictor)):
        picked = make_repairer("mortar-select", dataclasses.replace(artefacts, select_settings={"method": chosen}))
        assert type(picked) is type(make_repairer(chosen, artefacts)) and picked.predictor is predictor
    assert isinstance(make_repairer("mortar-select", dataclasses.replace(artefacts, select_settings={"method": "none"})),
                      NoRepair)
    with pytest.raises(ValueError, match="mortar-select chooses among none, mortar, mortar-cf, not 'sham'"):
        make_repairer("mortar-select", dataclasses.replace(artefacts, select_settings={"method": "sham"}))
    with pytest.raises(ValueError, match="'mortar-select' needs a fitted select settings"):
        make_repairer("mortar-select", dataclasses.replace(artefacts, select_settings=None))


@pytest.mark.parametrize("method, field, candidates, stranger", [
    ("mortar-select-sign", "sign_select_settings", ("mortar", "mortar-sign"), "mortar-cf"),
    ("mortar-select-nm", "nm_select_settings", ("mortar", "nm100"), "co100"),
    ("mortar-select-union", "union_select_settings", ("mortar", "mortar-cf", "nm100"), "mortar-sign")])
def test_a_selecting_variant_builds_the_candidate_its_validation_chose(artefacts, method, field, candidates, stranger):
    """mortar-select-sign chooses between the two monitors of the noisy data, mortar-select-nm
    between MORTAR's short BIM and Nelder-Mead's long search on the same M, mortar-select-union
    among those and mortar-cf's carried patch on the counterfactual M."""
    for chosen in candidates:
        picked = make_repairer(method, dataclasses.replace(artefacts, **{field: {"method": chosen}}))
        twin = make_repairer(chosen, artefacts)
        assert type(picked) is type(twin) and picked.predictor is twin.predictor
        rng = np.random.default_rng(0)
        for obs, action in zip(rng.normal(size=(5, OBS_DIM)), rng.uniform(-1, 1, (5, TASK.action_dim))):
            assert np.array_equal(picked.repair(obs, action)[0], twin.repair(obs, action)[0])
    assert isinstance(make_repairer(method, dataclasses.replace(artefacts, **{field: {"method": "none"}})), NoRepair)
    with pytest.raises(ValueError, match=f"{method} chooses among none, {', '.join(candidates)}, not '{stranger}'"):
        make_repairer(method, dataclasses.replace(artefacts, **{field: {"method": stranger}}))
    with pytest.raises(ValueError, match=f"'{method}' needs a fitted {field.replace('_', ' ')}"):
        make_repairer(method, dataclasses.replace(artefacts, **{field: None}))


def test_unknown_names_list_the_choices(artefacts):
    from mortar_bench.tasks import UnknownNameError

    with pytest.raises(UnknownNameError, match=re.escape("unknown repairer 'bim'; choose one of: none, mortar, mortar+, safeexp")):
        make_repairer("bim", artefacts)
    with pytest.raises(ValueError, match="needs a fitted predictor"):
        make_repairer("mortar", Artefacts())


def test_a_users_repairer_is_one_class_and_one_line(monkeypatch, artefacts):
    from mortar_bench import repairers

    monkeypatch.setattr(repairers, "_registered", {})

    class Halve:
        def repair(self, obs, action):
            return np.asarray(action) / 2, {"repaired": True, "psi_before": 0.0, "psi_after": 0.0,
                                             "model_evals": 0, "seconds": 0.0}

    repairers.register_repairer("halve", lambda artefacts: Halve(), needs=())
    out, _ = make_repairer("halve", artefacts).repair(np.zeros(OBS_DIM), np.ones(3))
    np.testing.assert_array_equal(out, 0.5)
    # a cell fits only what its methods read
    assert repairers.artefacts_needed(["none", "halve"]) == set()
    assert repairers.artefacts_needed(["none", "safeexp", "co3"]) == {"safety_layer", "predictor"}
    with pytest.raises(ValueError, match="exists already"):
        repairers.register_repairer("mortar", lambda artefacts: Halve())
