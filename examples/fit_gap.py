"""Is the paper's M short on a dataset because of its fit or because of what the observation holds?

On one dataset and spec, on the same 7:1:2 trajectory split and test pairs, prints the ROC-AUC on
all test pairs and on the undecided ones (whose label the running robustness does not fix yet) of:
the paper's fit (M → ψ, standardised inputs); the sign fit (M → sign ψ, rank-scaled observations,
what `mortar-sign` repairs with); and gradient-boosted trees (sklearn's HistGradientBoosting, no
gradient for repair, a check on what a flexible model reads from the same inputs), on (s, a), on s
alone and on (s, a) without the running robustness. Trees far above the paper's fit mean the
inputs hold what M misses; trees no better mean the gap is the observation's.

    python examples/fit_gap.py DATASET.npz SPEC

A harness cell's dataset is `.cache/harness/dataset/<pipeline.dataset>` on the machine that ran it.
"""
import sys

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.metrics import roc_auc_score

from mortar_bench.mortar import fit
from mortar_bench.mortar.dataset import Dataset
from mortar_bench.mortar.diagnostics import decided
from mortar_bench.mortar.predictor import split_trajectories
from mortar_bench.tasks import get_task


def aucs(unsafe: np.ndarray, undecided: np.ndarray, safe_score: np.ndarray) -> tuple[float, float]:
    return float(roc_auc_score(unsafe, -safe_score)), float(roc_auc_score(unsafe[undecided], -safe_score[undecided]))


def main(dataset: Dataset, spec: str, max_epochs: int = 200) -> dict[str, tuple[float, float]]:
    """Prints and returns, per model, (AUC, undecided AUC) on the test pairs."""
    task = get_task(dataset.meta["task"])
    train, _, test = (np.flatnonzero(np.isin(dataset.traj, t)) for t in split_trajectories(dataset.n_trajectories, 0))
    x = np.concatenate([dataset.obs, dataset.act], axis=1)
    unsafe = dataset.labels(spec)[test] <= 0
    undecided = ~decided(task, spec, dataset.obs[test])
    print(f"{dataset.meta['backend']} {task.name} {dataset.meta['policy']}, {spec}: "
          f"{len(test)} test pairs, {undecided.mean():.2f} undecided, {unsafe.mean():.2f} unsafe")
    found = {}
    for name, recipe in (("paper's fit (ψ, standardised)", {}),
                         ("sign fit (sign ψ, rank-scaled)", {"target": "sign", "obs_scaling": "rank"})):
        fast = fit(dataset, spec, seed=0, max_epochs=max_epochs, diagnostics=False, **recipe).fast()
        found[name] = aucs(unsafe, undecided, fast.predict(dataset.obs[test], dataset.act[test]))
    running = set(range(task.feature_slice("running_robustness").start, task.feature_slice("running_robustness").stop))
    obs_dim = dataset.obs.shape[1]
    for name, columns in (("trees on (s, a)", range(x.shape[1])), ("trees on s", range(obs_dim)),
                          ("trees on (s, a) without the running robustness",
                           [c for c in range(x.shape[1]) if c not in running])):
        columns = list(columns)
        trees = HistGradientBoostingClassifier(max_iter=300, random_state=0)
        trees.fit(x[train][:, columns], dataset.labels(spec)[train] > 0)
        found[name] = aucs(unsafe, undecided, trees.predict_proba(x[test][:, columns])[:, 1])
    for name, (every, open_) in found.items():
        print(f"{name:48s} AUC {every:.3f}   undecided AUC {open_:.3f}")
    return found


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(Dataset.load(sys.argv[1]), sys.argv[2])
