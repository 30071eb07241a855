"""Repairers by name: the built-in ones, run-time registrations and third-party ones that
packages declare under the ``mortar_bench.repairers`` entry-point group.

Every repairer is built by a factory from the same fitted artefacts (:class:`Artefacts`)
and implements ``repair(obs, action) -> (action, info)``, so the harness compares methods
by name alone. A user's own repairer is one class and one registration line."""
from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Callable

import numpy as np

from mortar_bench.mortar.predictor import FastPredictor
from mortar_bench.mortar.repair import (ALPHA, CarriedMortarRepairer, MortarRepairer, Repairer, ShamRepairer,
                                        carry_decay, finite_input)
from mortar_bench.tasks import UnknownNameError

ENTRY_POINT_GROUP = "mortar_bench.repairers"


@dataclass(frozen=True)
class Artefacts:
    """What a cell has fitted for its repairers: MORTAR's predictor (``FastPredictor``)
    and, where a method needs them, the SafeExp safety layer and the BIM settings chosen on
    validation seeds (``{"epsilon": ..., "iterations": ...}``, for ``mortar+``), and the
    predictor fitted on counterfactual branches of the policy's own episodes (for
    ``mortar-cf``, :mod:`mortar_bench.mortar.branches`) with the choice, on validation seeds,
    whether to use it at all (``cf_settings``, for ``mortar-cf+``), and the repairer chosen
    on validation seeds among :data:`SELECTABLE` (``select_settings``, for ``mortar-select``), and
    M fitted to the sign of ψ on rank-scaled observations (``sign_predictor``, for
    ``mortar-sign``) with the choice among :data:`SIGN_SELECTABLE` (``sign_select_settings``, for
    ``mortar-select-sign``), and the choices among :data:`NM_SELECTABLE` (``nm_select_settings``, for
    ``mortar-select-nm``) and :data:`UNION_SELECTABLE` (``union_select_settings``, for
    ``mortar-select-union``). ``alpha`` is
    the patch scale α every predictor-based repairer applies (paper §3.3), so that a study of
    α (``repair-eval --alpha``) goes through the same factories as the harness."""

    predictor: FastPredictor | None = None
    safety_layer: Any = None
    bim_settings: dict[str, Any] | None = None
    branch_predictor: FastPredictor | None = None
    cf_settings: dict[str, Any] | None = None
    select_settings: dict[str, Any] | None = None
    sign_predictor: FastPredictor | None = None
    sign_select_settings: dict[str, Any] | None = None
    nm_select_settings: dict[str, Any] | None = None
    union_select_settings: dict[str, Any] | None = None
    alpha: float = ALPHA

    def need(self, what: str, method: str) -> Any:
        value = getattr(self, what)
        if value is None:
            raise ValueError(f"repairer {method!r} needs a fitted {what.replace('_', ' ')}")
        return value


Factory = Callable[[Artefacts], Repairer]


class NoRepair:
    """Passes every action through: the original policy, measured like the others."""

    def repair(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        start = time.perf_counter()
        finite_input("observation", obs)
        a = finite_input("action", action)
        return a, {"repaired": False, "psi_before": float("nan"), "psi_after": float("nan"), "model_evals": 0,
                   "seconds": time.perf_counter() - start}


def _optimiser(method: str, iterations: int) -> Factory:
    def build(artefacts: Artefacts) -> Repairer:
        from mortar_bench.baselines.optimisers import OptimiserRepairer

        return OptimiserRepairer(artefacts.need("predictor", f"{method}({iterations})"), method, iterations,
                                 alpha=artefacts.alpha)

    return build


def _tuned_mortar(artefacts: Artefacts) -> Repairer:
    """mortar+: the BIM settings chosen on validation seeds; zero iterations is the choice not to repair."""
    predictor, settings = artefacts.need("predictor", "mortar+"), artefacts.need("bim_settings", "mortar+")
    if settings["iterations"] == 0:
        return NoRepair()
    return MortarRepairer(predictor, alpha=artefacts.alpha, **settings)


def _carried(what: str, method: str, settings: str | None = None) -> Factory:
    """A carried-patch MORTAR on the ``what`` predictor; with ``settings``, the BIM settings
    chosen on validation seeds, zero iterations being the choice not to repair."""
    def build(artefacts: Artefacts) -> Repairer:
        chosen = artefacts.need(settings, method) if settings else {}
        if chosen.get("iterations", 1) == 0:
            return NoRepair()
        predictor = artefacts.need(what, method)
        return CarriedMortarRepairer(predictor, carry_decay(predictor.meta["task"]), alpha=artefacts.alpha, **chosen)

    return build


#: what mortar-select chooses among, not repairing first (so it wins ties): the paper's
#: MORTAR on the noisy-data predictor and mortar-cf on the counterfactual one
SELECTABLE = ("none", "mortar", "mortar-cf")
#: what mortar-select-sign chooses among: the two monitors fitted on the same noisy dataset,
#: which under action-noise gain on different cells, and no counterfactual branches to collect
SIGN_SELECTABLE = ("none", "mortar", "mortar-sign")
#: what mortar-select-nm chooses among: MORTAR's few short steps, or its repair problem solved to
#: the end by Nelder-Mead (NM(100)), which under action-noise takes the noise back out of the
#: action where 3 × 0.1 cannot and without a fault follows M's error off course; Nelder-Mead
#: rather than COBYLA because its 100-iteration repair costs about a twentieth as much (make bench)
NM_SELECTABLE = ("none", "mortar", "nm100")
#: what mortar-select-union chooses among: mortar-select's and mortar-select-nm's candidates
#: together, since they gain on different cells (mortar-cf where a carried patch on the policy's
#: own outcomes helps, NM(100) where the long search takes action noise back out); the paper's
#: MORTAR before the two it competes with, so it wins their ties
UNION_SELECTABLE = ("none", "mortar", "mortar-cf", "nm100")


def _selected(method: str, settings: str, candidates: tuple[str, ...]) -> Factory:
    """A repairer picked per cell on validation seeds among ``candidates``, so the choice
    between predictors (and not repairing) is never made on evaluation seeds."""

    def build(artefacts: Artefacts) -> Repairer:
        chosen = artefacts.need(settings, method)["method"]
        if chosen not in candidates:
            raise ValueError(f"{method} chooses among {', '.join(candidates)}, not {chosen!r}")
        return make_repairer(chosen, artefacts)

    return build


def _safeexp(artefacts: Artefacts) -> Repairer:
    return artefacts.need("safety_layer", "safeexp")


@dataclass(frozen=True)
class RepairerEntry:
    name: str
    target: str | Factory  # "package.module:factory", or the factory itself
    description: str = ""
    source: str = "builtin"
    #: the Artefacts fields its factory reads, so a cell fits only what its methods use
    needs: tuple[str, ...] = ("predictor",)

    def load(self) -> Factory:
        if callable(self.target):
            return self.target
        module, _, attr = self.target.partition(":")
        return getattr(importlib.import_module(module), attr)


BUILTIN_REPAIRERS: tuple[RepairerEntry, ...] = (
    RepairerEntry("none", lambda artefacts: NoRepair(), "the original policy's action, unchanged", needs=()),
    RepairerEntry("mortar", lambda artefacts: MortarRepairer(artefacts.need("predictor", "mortar"), alpha=artefacts.alpha),
                  "MORTAR: targeted BIM on the action, 3 steps of ε = 0.1 (paper §3.3)"),
    RepairerEntry("mortar+", _tuned_mortar,
                  "MORTAR with its step size ε and iteration count, or no repair at all, chosen per cell on "
                  "validation seeds", needs=("predictor", "bim_settings")),
    RepairerEntry("safeexp", _safeexp, "SafeExp safety layer (Dalal et al. 2018): linearised per-step constraint",
                  needs=("safety_layer",)),
    RepairerEntry("nm3", _optimiser("Nelder-Mead", 3), "MORTAR's repair problem, Nelder-Mead, 3 iterations"),
    RepairerEntry("nm100", _optimiser("Nelder-Mead", 100), "MORTAR's repair problem, Nelder-Mead, 100 iterations"),
    RepairerEntry("co3", _optimiser("COBYLA", 3), "MORTAR's repair problem, COBYLA, 3 evaluations"),
    RepairerEntry("co100", _optimiser("COBYLA", 100), "MORTAR's repair problem, COBYLA, 100 evaluations"),
    RepairerEntry("mortar-carry", _carried("predictor", "mortar-carry"), "MORTAR whose patch carries over to the next "
                  "actions, decaying like the collection noise M was fitted on (ρ = exp(−dt/0.25 s))"),
    RepairerEntry("mortar-cf", _carried("branch_predictor", "mortar-cf"),
                  "mortar-carry with M fitted on counterfactual branches of the policy's own episodes (a perturbed "
                  "action for 0.25 s from a saved state, then the policy), not on noisy trajectories",
                  needs=("branch_predictor",)),
    RepairerEntry("mortar-cf+", _carried("branch_predictor", "mortar-cf+", "cf_settings"),
                  "mortar-cf where the cell's validation seeds say it does better than not repairing, the original "
                  "action elsewhere (mortar+'s rule)", needs=("branch_predictor", "cf_settings")),
    RepairerEntry("mortar-select", _selected("mortar-select", "select_settings", SELECTABLE),
                  "whichever of not repairing, MORTAR and mortar-cf does best on the cell's validation seeds "
                  "(not repairing wins ties)", needs=("predictor", "branch_predictor", "select_settings")),
    RepairerEntry("mortar-sign", lambda artefacts: MortarRepairer(artefacts.need("sign_predictor", "mortar-sign"),
                                                                  alpha=artefacts.alpha),
                  "MORTAR's repair on M fitted to the sign of ψ (+1 safe, −1 unsafe) with rank-scaled observations, "
                  "a better monitor of the pairs the running robustness leaves open", needs=("sign_predictor",)),
    RepairerEntry("mortar-select-sign", _selected("mortar-select-sign", "sign_select_settings", SIGN_SELECTABLE),
                  "whichever of not repairing, MORTAR and mortar-sign does best on the cell's validation seeds "
                  "(not repairing wins ties)", needs=("predictor", "sign_predictor", "sign_select_settings")),
    RepairerEntry("mortar-select-nm", _selected("mortar-select-nm", "nm_select_settings", NM_SELECTABLE),
                  "whichever of not repairing, MORTAR and MORTAR's repair problem solved by Nelder-Mead (NM(100)) "
                  "does best on the cell's validation seeds (not repairing wins ties)",
                  needs=("predictor", "nm_select_settings")),
    RepairerEntry("mortar-select-union", _selected("mortar-select-union", "union_select_settings", UNION_SELECTABLE),
                  "whichever of not repairing, MORTAR, mortar-cf and NM(100) does best on the cell's validation seeds "
                  "(not repairing wins ties)", needs=("predictor", "branch_predictor", "union_select_settings")),
    RepairerEntry("sham", lambda artefacts: ShamRepairer(artefacts.need("predictor", "sham"), alpha=artefacts.alpha),
                  "control: MORTAR's monitor and step budget with random step signs instead of ∇ₐM's",
                  needs=("predictor",)),
)

_registered: dict[str, RepairerEntry] = {}


def register_repairer(name: str, factory: Factory, description: str = "", replace: bool = False,
                      needs: tuple[str, ...] = ("predictor",)) -> None:
    """Register ``factory(artefacts) -> repairer`` under ``name`` at run time; a taken name
    raises ``ValueError`` unless ``replace`` is true. ``needs``: the Artefacts it reads."""
    if not replace and name in repairer_entries():
        raise ValueError(f"a repairer named {name!r} exists already ({repairer_entries()[name].source}); "
                         "pass replace=True to replace it")
    _registered[name] = RepairerEntry(name, factory, description, source="runtime", needs=needs)


def repairer_entries() -> dict[str, RepairerEntry]:
    """Built-ins first; an entry point may not shadow a built-in; run-time registrations win."""
    entries = {e.name: e for e in BUILTIN_REPAIRERS}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        entries.setdefault(ep.name, RepairerEntry(ep.name, ep.value, source=f"entry point ({ep.dist.name if ep.dist else '?'})"))
    entries.update(_registered)
    return entries


def artefacts_needed(methods) -> set[str]:
    """The Artefacts fields that ``methods`` read between them."""
    entries = repairer_entries()
    return {need for m in methods for need in entries[m].needs}


def make_repairer(name: str, artefacts: Artefacts) -> Repairer:
    entries = repairer_entries()
    if name not in entries:
        raise UnknownNameError(f"unknown repairer {name!r}; choose one of: {', '.join(entries)}")
    return entries[name].load()(artefacts)


def repairers_built_from(artefact: str) -> list[str]:
    """The repairers that one fitted ``artefact`` alone can build (``"predictor"`` or
    ``"safety_layer"``): what ``repair-eval`` can run from the one file it is given."""
    return [name for name, entry in repairer_entries().items() if entry.needs and set(entry.needs) <= {artefact}]
