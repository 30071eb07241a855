"""results/rq1.md: the predictor beside the trivial baselines, and the count of fits meeting the goals."""
import json

from mortar_bench.report.rq1 import DiagnosticSummary, render_rq1


def diagnostics(model, sign, undecided_auc=0.95, degenerate=False):
    """Fit diagnostics with the model's and the sign rule's (accuracy, AUC) as given."""
    values = {"majority": (0.6, 0.5), "sign_of_running": sign, "state_only": (0.85, 0.9), "model": model}
    return {"all": {k: {"accuracy": a, "roc_auc": auc} for k, (a, auc) in values.items()},
            "undecided": {k: {"accuracy": 0.5, "roc_auc": undecided_auc if k == "model" else 0.6} for k in values},
            "undecided_fraction": 0.4, "degenerate": degenerate,
            "bim_step": {"unsafe_predicted_pairs": 10, "step_to_spread": 0.02, "step_crosses_threshold": 0.1}}


def test_rq1_report_reads_scripted_and_zoo_rows(tmp_path):
    collect = {"trajectories": 10, "sigma": 0.5, "standard": {"success_rate": 0.6}}
    fit = {"specs": {"standard": {"accuracy": 0.8, "f1": 0.7, "roc_auc": 0.9, "mse": 0.01, "unsafe_predicted_safe": 0.2}}}
    for stem in ("mujoco_cube_stack", "pybullet_point_reach_zoo-ppo"):
        (tmp_path / f"{stem}_collect.json").write_text(json.dumps(collect))
        (tmp_path / f"{stem}_fit.json").write_text(json.dumps(fit))
    md = render_rq1(tmp_path)
    # a fit made before the baselines: the model's own accuracy and AUC beside dashes
    assert "| mujoco | cube_stack | scripted | standard | 10 | 0.5 | 0.60 | 0.700 | 1.00e-02 | 0.200 | " \
           "– / – / – / 0.80 | – / – / – / 0.90 | – | – | – |" in md
    assert "| pybullet | point_reach | zoo-ppo | standard |" in md


def test_rq1_report_puts_the_baselines_and_the_bim_step_beside_the_model(tmp_path):
    collect = {"trajectories": 10, "sigma": 0.5, "standard": {"success_rate": 0.6}, "strict": {"success_rate": 0.02}}
    fit = {"specs": {spec: {"accuracy": 0.9, "f1": 0.7, "roc_auc": 0.9, "mse": 0.01, "unsafe_predicted_safe": 0.2,
                            "rq1": diagnostics((0.9, 0.95), (0.8, 0.85), degenerate=spec == "strict")}
                     for spec in ("standard", "strict")}}
    (tmp_path / "mujoco_cube_stack_collect.json").write_text(json.dumps(collect))
    (tmp_path / "mujoco_cube_stack_fit.json").write_text(json.dumps(fit))
    md = render_rq1(tmp_path)
    assert "| 0.60 / 0.80 / 0.85 / 0.90 | 0.50 / 0.85 / 0.90 / 0.95 | 0.40 | 0.60 / 0.60 / 0.60 / 0.95 | 0.020 (0.10) |" in md
    assert "| strict (degenerate) |" in md
    assert "Means over 1 fits (1 degenerate" in md and "on 1 of 1" in md


def test_summary_counts_the_fits_that_beat_every_baseline():
    summary = DiagnosticSummary()
    summary.add(diagnostics((0.9, 0.95), (0.8, 0.85)))  # beats both, undecided AUC 0.95
    summary.add(diagnostics((0.9, 0.95), (0.92, 0.85), undecided_auc=0.7))  # the sign rule is more accurate
    summary.add(diagnostics((0.9, 0.80), (0.8, 0.85)))  # the sign rule has the higher AUC
    summary.add(diagnostics((0.1, 0.1), (0.9, 0.9), degenerate=True))  # left out
    summary.add(None)  # a fit before the baselines: left out
    text = summary.text()
    assert "Means over 3 fits (1 degenerate" in text
    assert "in accuracy and in AUC, on 1 of 3; its undecided-pair AUC reaches 0.90 on 2 of 3." in text
    assert "accuracy M(s,a) 0.900" in text and "accuracy sign 0.840" in text
