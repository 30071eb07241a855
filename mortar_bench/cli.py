"""``mortar-bench``: compare runtime repairers of robot controllers across simulators."""
from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from mortar_bench import __version__
from mortar_bench.backends import BackendNotInstalledError, backend_entries
from mortar_bench.commands import ceiling as ceiling_commands
from mortar_bench.commands import harness as harness_commands
from mortar_bench.commands.common import UsageError, add_jobs as _add_jobs, add_json as _add_json
from mortar_bench.commands.common import positive_int as _positive_int
from mortar_bench.io import InputFileError, check_file
from mortar_bench.mortar.repair import ALPHA
from mortar_bench.mortar.predictor import OBS_SCALINGS, TARGETS
from mortar_bench.policies.zoo import PolicyFileError
from mortar_bench.policies.base import POLICY_KINDS
from mortar_bench.tasks import TASKS, UnknownNameError, get_task
from mortar_bench.tasks.stl import describe

EXIT_USAGE = 2
DEFAULT_BENCHMARKS = "results/benchmarks/step_speed.json"


def _cmd_list(args: argparse.Namespace) -> int:
    tasks = [
        {
            "name": t.name,
            "gymnasium_id": f"mortar_bench/{t.env_id}",
            "description": t.description,
            "action_dim": t.action_dim,
            "obs_dim": t.obs_dim,
            "specs": {name: describe(f) for name, f in t.specs.items()},
        }
        for t in TASKS.values()
    ]
    backends = [
        {"name": e.name, "installed": e.installed, "missing": list(e.missing),
         "install": f"pip install 'mortar-bench[{e.extra}]'" if e.extra else None, "source": e.source}
        for e in backend_entries().values()
    ]
    from mortar_bench.repairers import repairer_entries

    repairers = [{"name": e.name, "description": e.description, "source": e.source}
                 for e in repairer_entries().values()]
    if args.json:
        print(json.dumps({"tasks": tasks, "backends": backends, "repairers": repairers}, ensure_ascii=False))
        return 0
    print("Tasks")
    for t in tasks:
        print(f"  {t['name']:<13} {t['gymnasium_id']:<29} obs {t['obs_dim']:>2}  action {t['action_dim']}")
        for spec, text in t["specs"].items():
            print(f"  {'':<13} {spec:<9} {text}")
    print("Backends")
    for b in backends:
        status = "installed" if b["installed"] else f"missing {', '.join(b['missing'])} ({b['install']})"
        print(f"  {b['name']:<13} {status}  [{b['source']}]")
    print("Repairers")
    width = max(len(r["name"]) for r in repairers)  # a user's repairer may have a longer name
    for r in repairers:
        print(f"  {r['name']:<{width}} {r['description']}  [{r['source']}]")
    return 0


def _cmd_rollout(args: argparse.Namespace) -> int:
    from mortar_bench.env import MortarEnv
    from mortar_bench.policies import make_policy
    from mortar_bench.rollout import summarise, timed_rollout

    env = MortarEnv(args.task, backend=args.backend)
    if args.trust_policy:
        from mortar_bench.policies.zoo import load_trusted_policy

        policy = load_trusted_policy(args.trust_policy, args.algo)
        args.policy = f"file:{args.trust_policy}"
    else:
        policy = make_policy(args.policy, env.task, seed=args.seed, backend=args.backend)
    episodes, steps_per_second = timed_rollout(env, policy, args.episodes, args.seed, progress=sys.stderr.isatty())
    env.close()
    summary = summarise(episodes)
    report = {
        "backend": args.backend, "task": args.task, "policy": args.policy, "episodes": args.episodes,
        "seed": args.seed, "steps_per_second": steps_per_second, "specs": summary,
    }
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"{args.policy} policy on {args.task} ({args.backend}), {args.episodes} episodes from seed {args.seed}")
    print(f"{'spec':<9} {'success':>8} {'rob mean':>9} {'rob min':>9} {'rob max':>9} {'sim errors':>10}")
    for spec, s in summary.items():
        fmt = lambda v: f"{v:9.4f}" if v is not None else f"{'-':>9}"  # noqa: E731
        print(f"{spec:<9} {s['success_rate']:8.2f} {fmt(s['robustness_mean'])} {fmt(s['robustness_min'])} "
              f"{fmt(s['robustness_max'])} {s['sim_errors']:10d}")
    print(f"{steps_per_second:.0f} control steps/s")
    return 0


def _cmd_backends_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mortar_bench.report.backends import run_report, speed_rows, write_report

    if args.benchmarks is None:
        benchmarks = Path(DEFAULT_BENCHMARKS)  # figures if `make bench` has run, else none
    else:
        benchmarks = check_file(args.benchmarks, "a pytest-benchmark JSON file from `make bench`", "Make one with: make bench")
    speed_rows(benchmarks)  # a damaged file fails now, not after every cell has run
    results = run_report(args.episodes, args.seed, args.jobs, progress=sys.stderr.isatty())
    md, js = write_report(results, Path(args.out), benchmarks)
    print(f"wrote {md} and {js}")
    return 0


def _noise(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0 or 'auto', got {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0 or 'auto', got {text!r}")
    return value


def _branches(text: str) -> tuple[int, int]:
    points, sep, actions = text.lower().partition("x")
    if not (sep and points.isdigit() and actions.isdigit() and int(points) > 0 and int(actions) > 0):
        raise argparse.ArgumentTypeError(f"expected POINTSxACTIONS with two positive whole numbers (e.g. 4x4), got {text!r}")
    return int(points), int(actions)


def _cmd_collect(args: argparse.Namespace) -> int:
    from mortar_bench.backends import get_backend
    from mortar_bench.mortar.collect import NoiseSearchError, collect
    from mortar_bench.policies.base import check_policy_kind
    from mortar_bench.report.rq1 import collection_summary

    get_task(args.task)  # fail on bad names before any worker starts
    check_policy_kind(args.policy)
    get_backend(args.backend)
    out = args.out or f".cache/datasets/{args.backend}_{args.task}_{args.policy.replace(':', '-')}.npz"
    try:
        if args.branches:
            if args.noise == "auto" or args.burst is not None:
                raise UsageError("--branches takes the branches' noise σ from --noise (a number, not auto) "
                                 "and no --burst; see `mortar-bench collect --help`")
            from mortar_bench.mortar.branches import BranchPlan, collect_branches

            points, actions = args.branches
            plan = BranchPlan(points, actions, float(args.noise), args.branch_hold)
            dataset = collect_branches(args.backend, args.task, args.policy, args.trajectories, plan, args.seed,
                                       args.jobs, progress=sys.stderr.isatty())
        else:
            dataset = collect(args.backend, args.task, args.policy, args.trajectories, args.noise, args.seed,
                              args.jobs, progress=sys.stderr.isatty(), burst=args.burst)
    except NoiseSearchError as err:
        print(f"mortar-bench: error: {err}", file=sys.stderr)
        return 1
    path = dataset.save(out)
    report = collection_summary(dataset, path)
    if args.json:
        print(json.dumps(report))
    else:
        print(f"wrote {path}: {report['trajectories']} trajectories, {report['pairs']} pairs, noise σ = {report['sigma']:.3g}")
        for spec in dataset.scores:
            s = report[spec]
            print(f"  {spec:<9} noisy success {s['success_rate']:.2f}, score {s['score_mean']:+.4f} ± {s['score_std']:.4f}")
            if "branch_labels" in report:
                b = report["branch_labels"][spec]
                print(f"            branches: {b['disagreeing_points']:.0%} of {b['branch_points']} branch points end "
                      f"with mixed labels; {b['flipped_branches']:.0%} of {b['branches']} branches flip the base's label")
    return 0


def _dataset_specs(dataset, choice: str) -> list[str]:
    """``--spec``: one of the dataset's specs, or all of them."""
    if choice == "all":
        return list(dataset.scores)
    if choice not in dataset.scores:
        raise UsageError(f"dataset has no {choice!r} scores; choose one of: {', '.join(dataset.scores)}, all")
    return [choice]


def _cmd_fit(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mortar_bench.mortar import Dataset, FitError, fit
    from mortar_bench.report.rq1 import fit_summary, rq1_baseline_lines

    path = Path(args.dataset)
    dataset = Dataset.load(path)
    specs = _dataset_specs(dataset, args.spec)
    reports = {}
    for spec in specs:
        try:
            trained = fit(dataset, spec, seed=args.seed, progress=sys.stderr.isatty(), target=args.target,
                          obs_scaling=args.obs_scaling)
        except FitError as err:
            print(f"mortar-bench: error: {err}", file=sys.stderr)
            return 1
        recipe = "" if (args.target, args.obs_scaling) == ("psi", "standard") else f"_{args.target}-{args.obs_scaling}"
        reports[spec] = fit_summary(trained, trained.save(Path(args.out_dir) / f"{path.stem}_{spec}{recipe}.pt"))
    if args.json:
        print(json.dumps({"dataset": str(path), "specs": reports}))
    else:
        print(f"{'spec':<9} {'accuracy':>8} {'F1':>6} {'AUC':>6} {'MSE':>9} {'unsafe→safe':>11}  predictor")
        for spec, r in reports.items():
            print(f"{spec:<9} {r['accuracy']:8.3f} {r['f1']:6.3f} {r['roc_auc']:6.3f} {r['mse']:9.2e} "
                  f"{r['unsafe_predicted_safe']:11.3f}  {r['predictor']}")
        for spec, r in reports.items():
            diag = r.get("rq1")
            if diag:
                print(f"{spec}: " + rq1_baseline_lines(diag))
    return 0


def _cmd_fit_safeexp(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mortar_bench.baselines.safeexp import fit_safety_layer
    from mortar_bench.mortar import Dataset

    path = Path(args.dataset)
    dataset = Dataset.load(path)
    specs = _dataset_specs(dataset, args.spec)
    reports = {}
    for spec in specs:
        layer = fit_safety_layer(dataset, spec, seed=args.seed)
        saved = layer.save(Path(args.out_dir) / f"{path.stem}_{spec}_safeexp.pt")
        reports[spec] = {"safety_layer": str(saved), **{k: layer.meta[k] for k in (
            "constraints", "test_r2_next_constraint", "test_r2_constraint_change", "test_transitions")}}
    if args.json:
        print(json.dumps({"dataset": str(path), "specs": reports}))
    else:
        print(f"{'spec':<9} {'constraints':>11} {'R² c(s′)':>9} {'R² Δc':>7}  safety layer")
        for spec, r in reports.items():
            print(f"{spec:<9} {r['constraints']:11d} {r['test_r2_next_constraint']:9.3f} "
                  f"{r['test_r2_constraint_change']:7.3f}  {r['safety_layer']}")
    return 0


def _cmd_repair_eval(args: argparse.Namespace) -> int:
    from mortar_bench.mortar.evaluate import evaluate_repair

    kind, model = ("safety_layer", args.safety_layer) if args.safety_layer else ("predictor", args.predictor)
    repairer = args.repairer or ("safeexp" if kind == "safety_layer" else "mortar")
    report = evaluate_repair(model, args.episodes, args.alpha, args.noise, args.jobs, args.seed, repairer, kind)
    if args.json:
        print(json.dumps(report))
    else:
        alpha = f", α = {report['alpha']:g}" if kind == "predictor" else ""
        print(f"{report['task']} ({report['backend']}), {report['policy']} policy with noise σ = {report['sigma']:.3g}, "
              f"{report['episodes']} episodes, {report['spec']} spec{alpha}")
        print(f"  success without repair {report['success_original']:.2f}, with {report['repairer']} {report['success_repaired']:.2f}")
        print(f"  repaired {report['repair_rate']:.1%} of steps, {report['repair_seconds_per_step'] * 1e6:.0f} µs per step")
    return 0


def _cmd_rq1(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mortar_bench.backends import get_backend
    from mortar_bench.mortar.collect import NoiseSearchError
    from mortar_bench.policies.base import check_policy_kind
    from mortar_bench.harness.rq1 import run_rq1

    get_backend(args.backend)
    tasks = list(TASKS) if args.tasks == "all" else [t.strip() for t in args.tasks.split(",")]
    for task in tasks:
        if task not in TASKS:
            raise UnknownNameError(f"unknown task {task!r}; choose from: {', '.join(TASKS)} (or all)")
    policies = [p.strip() for p in args.policies.split(",")]
    for policy in policies:
        check_policy_kind(policy)
    try:
        run_rq1(args.backend, tasks, policies, args.trajectories, args.jobs, Path(args.folder), force=args.force,
                progress=sys.stderr.isatty())
    except NoiseSearchError as err:
        print(f"mortar-bench: error: {err}", file=sys.stderr)
        return 1
    return _cmd_rq1_report(args)


def _cmd_rq1_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mortar_bench.io import write_atomic
    from mortar_bench.report.rq1 import render_rq1

    folder = Path(args.folder)
    if not any(folder.glob("*_fit.json")):
        raise UsageError(f"no *_fit.json files in {folder}; run `mortar-bench rq1` first")
    path = write_atomic(args.out, render_rq1(folder))
    print(f"wrote {path}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from mortar_bench.backends import get_backend
    from mortar_bench.policies.hyperparams import hyperparameters
    from mortar_bench.policies.zoo import train_for_zoo

    hyperparameters(args.algo, args.task)  # fail on bad names before workers start
    get_backend(args.backend)
    report = train_for_zoo(args.backend, args.task, args.algo, args.steps, args.seed, args.envs, args.resume,
                           args.run_dir, args.add_to_zoo, args.note, progress=sys.stderr.isatty())
    print(json.dumps(report, indent=None if args.json else 1))
    return 0


def _zoo_key(text: str, option: str = "--reevaluate") -> tuple[str, str, str]:
    parts = text.split(":")
    if len(parts) != 3:
        raise UsageError(f"{option} takes BACKEND:TASK:ALGO (e.g. pybullet:peg_in_hole:ppo), got {text!r}")
    return parts[0], parts[1], parts[2]


def _replayed_rows(selector: str) -> list[dict]:
    """The manifest rows ``--replay`` names: one BACKEND:TASK:ALGO, a BACKEND, or ``all``."""
    from mortar_bench.policies.zoo import manifest, zoo_row

    if ":" in selector:
        backend, task, algo = _zoo_key(selector, "--replay")
        get_task(task)
        return [zoo_row(backend, task, algo)]
    rows = [r for r in manifest() if selector in ("all", r["backend"])]
    if not rows:
        backends = sorted({r["backend"] for r in manifest()})
        raise UsageError(f"--replay: the zoo has no rows for {selector!r}; give all, one of {', '.join(backends)}, "
                         "or BACKEND:TASK:ALGO")
    return rows


def _replay_zoo(selector: str, episodes: int, as_json: bool) -> int:
    """Exit status 1 if any row's replay disagrees with its recorded episodes."""
    from mortar_bench.policies.zoo import replay_zoo_row, zoo_name

    rows = _replayed_rows(selector)
    if not 1 <= episodes <= min(r["eval_episodes"] for r in rows):
        raise UsageError(f"--episodes must be between 1 and {min(r['eval_episodes'] for r in rows)}, got {episodes}")
    disagreeing = 0
    for row in rows:
        name = zoo_name(row["backend"], row["task"], row["algo"])
        for spec, check in replay_zoo_row(row, episodes, progress=sys.stderr.isatty()).items():
            disagreeing += not check.agrees
            if as_json:
                print(json.dumps({"row": name, "spec": spec, "agrees": check.agrees, "diverged": check.diverged,
                                  "flipped": check.flipped, "max_difference": check.max_difference,
                                  "success_recorded": check.success_recorded,
                                  "success_replayed": check.success_replayed}), flush=True)
            else:
                print(f"{name} {spec}: {'agrees' if check.agrees else 'DISAGREES'}: {check.describe()}", flush=True)
    return 1 if disagreeing else 0


def _cmd_zoo(args: argparse.Namespace) -> int:
    from mortar_bench.policies.zoo import manifest, reevaluate_zoo_row, zoo_table

    if args.replay:
        return _replay_zoo(args.replay, args.episodes, args.json)
    if args.reevaluate:
        backend, task, algo = _zoo_key(args.reevaluate)
        row = reevaluate_zoo_row(backend, task, algo, args.note, progress=sys.stderr.isatty())
        print(json.dumps({k: row[k] for k in ("backend", "task", "algo", "success_standard", "success_strict")}))
        return 0
    rows = manifest()
    if args.json:
        print(json.dumps(rows))
    elif not rows:
        print("the zoo is empty; add policies with `mortar-bench train ... --add-to-zoo`")
    else:
        print(zoo_table(rows, markdown=args.markdown), end="")
    return 0


def _add_target(p: argparse.ArgumentParser, policy: bool = True) -> None:
    """--backend, --task (and --policy): which controller runs on which task and simulator."""
    p.add_argument("--backend", default="mujoco", help="simulator backend (default: mujoco)")
    p.add_argument("--task", required=True, help=f"one of: {', '.join(TASKS)}")
    if policy:
        p.add_argument("--policy", default="scripted", help=f"one of: {', '.join(POLICY_KINDS)} (default: scripted)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mortar-bench", description=__doc__)
    parser.add_argument("--version", action="version", version=f"mortar-bench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="tasks with their STL specs, backends with their install status")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_list)

    harness_commands.register(sub)

    p = sub.add_parser("rollout", help="run a controller for seeded episodes; print success and robustness")
    _add_target(p)
    p.add_argument("--episodes", type=_positive_int, default=10, help="number of episodes (default: 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default: 0)")
    p.add_argument("--trust-policy", metavar="PATH",
                   help="load this SB3 policy zip from outside the zoo (it is a pickle: only files you trust)")
    p.add_argument("--algo", default="ppo", help="algorithm of --trust-policy: ppo or trpo (default: ppo)")
    _add_json(p)
    p.set_defaults(func=_cmd_rollout)

    p = sub.add_parser("backends-report", help="scripted and random controllers on every installed backend x task")
    p.add_argument("--episodes", type=_positive_int, default=50, help="episodes per cell (default: 50)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default: 0)")
    _add_jobs(p)
    p.add_argument("--out", default="results", help="folder for backends.md and backends.json (default: results)")
    p.add_argument("--benchmarks", help=f"pytest-benchmark JSON whose speed figures go in the report "
                   f"(default: {DEFAULT_BENCHMARKS} if it exists)")
    p.set_defaults(func=_cmd_backends_report)

    p = sub.add_parser("collect", help="noisy rollouts of a policy, every (s, a) labelled with its trajectory's STL score")
    _add_target(p)
    p.add_argument("--trajectories", type=_positive_int, default=1000, help="number of trajectories (default: 1000)")
    p.add_argument("--noise", type=_noise, default="auto",
                   help="action-noise σ, or 'auto' to find σ giving 0.4-0.8 noisy success (default: auto)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first trajectory (default: 0)")
    p.add_argument("--burst", type=float, default=None, metavar="SECONDS",
                   help="noise in one window of this length per trajectory, the policy alone around it "
                        "(default: noise on every step)")
    p.add_argument("--branches", type=_branches, metavar="POINTSxACTIONS",
                   help="counterfactual data: --trajectories base episodes of the policy alone, each branched at "
                        "POINTS saved states into ACTIONS perturbed branches (e.g. 4x4; needs --noise σ)")
    p.add_argument("--branch-hold", type=float, default=0.25, metavar="SECONDS",
                   help="with --branches: how long a branch's noise lasts before the policy takes over (default: 0.25)")
    _add_jobs(p)
    p.add_argument("--out", help="dataset file (default: .cache/datasets/BACKEND_TASK_POLICY.npz)")
    _add_json(p)
    p.set_defaults(func=_cmd_collect)

    p = sub.add_parser("fit", help="train the STL-score predictor on a dataset and report RQ1 metrics")
    p.add_argument("--dataset", required=True, help="a file written by `mortar-bench collect`")
    p.add_argument("--spec", default="all", help="standard, strict or all (default: all the dataset has)")
    p.add_argument("--seed", type=int, default=0, help="split and training seed (default: 0)")
    p.add_argument("--out-dir", default=".cache/predictors", help="folder for the checkpoints (default: .cache/predictors)")
    p.add_argument("--target", choices=TARGETS, default="psi",
                   help="what M learns: the trajectory's robustness psi (the paper's) or its sign (default: psi)")
    p.add_argument("--obs-scaling", choices=OBS_SCALINGS, default="standard",
                   help="observations standardised (the paper's) or rank-scaled to normal scores (default: standard)")
    _add_json(p)
    p.set_defaults(func=_cmd_fit)

    p = sub.add_parser("fit-safeexp", help="fit the SafeExp safety layer on a dataset; report held-out R²")
    p.add_argument("--dataset", required=True, help="a file written by `mortar-bench collect`")
    p.add_argument("--spec", default="all", help="standard, strict or all (default: all the dataset has)")
    p.add_argument("--seed", type=int, default=0, help="split and training seed (default: 0, as `fit`)")
    p.add_argument("--out-dir", default=".cache/predictors", help="folder for the layers (default: .cache/predictors)")
    _add_json(p)
    p.set_defaults(func=_cmd_fit_safeexp)

    p = sub.add_parser("repair-eval", help="success of the noisy policy without and with a repairer, on the same noise")
    model = p.add_mutually_exclusive_group(required=True)
    model.add_argument("--predictor", help="a checkpoint written by `mortar-bench fit`")
    model.add_argument("--safety-layer", help="a layer written by `mortar-bench fit-safeexp`, for --repairer safeexp")
    p.add_argument("--episodes", type=_positive_int, default=100, help="episodes (default: 100)")
    p.add_argument("--alpha", type=float, default=ALPHA, help=f"patch scale α of the predictor's repairers (default: {ALPHA:g})")
    p.add_argument("--repairer", default=None,
                   help="a repairer that needs only the given model: with --predictor mortar, sham (the same monitor "
                        "and step budget with random step signs), nm3, co100, ... (`mortar-bench list`; default: "
                        "mortar); with --safety-layer safeexp (the default)")
    p.add_argument("--noise", type=float, default=None, help="noise σ (default: the σ of the dataset the model was fitted on)")
    p.add_argument("--seed", type=int, default=0, help="offset of the evaluation seeds (default: 0)")
    _add_jobs(p)
    _add_json(p)
    p.set_defaults(func=_cmd_repair_eval)

    p = sub.add_parser("rq1", help="collect + fit for every task x policy (resumable), then the RQ1 table")
    p.add_argument("--backend", default="mujoco", help="simulator backend (default: mujoco)")
    p.add_argument("--tasks", default="all", help="comma-separated tasks, or all (default: all)")
    p.add_argument("--policies", default="scripted,zoo:ppo,zoo:trpo",
                   help="comma-separated policies; zoo ones the zoo lacks are skipped (default: scripted,zoo:ppo,zoo:trpo)")
    p.add_argument("--trajectories", type=_positive_int, default=2000, help="trajectories per cell (default: 2000)")
    _add_jobs(p)
    p.add_argument("--folder", default="results/rq1", help="folder for the JSON files (default: results/rq1)")
    p.add_argument("--out", default="results/rq1.md", help="markdown file to write (default: results/rq1.md)")
    p.add_argument("--force", action="store_true", help="redo cells whose JSON files exist")
    p.set_defaults(func=_cmd_rq1)

    p = sub.add_parser("rq1-report", help="RQ1 table from collect/fit JSON files")
    p.add_argument("--folder", default="results/rq1", help="folder of BACKEND_TASK_{collect,fit}.json (default: results/rq1)")
    p.add_argument("--out", default="results/rq1.md", help="markdown file to write (default: results/rq1.md)")
    p.set_defaults(func=_cmd_rq1_report)
    ceiling_commands.register(sub)

    p = sub.add_parser("train", help="train a PPO or TRPO controller (checkpointed, resumable)")
    _add_target(p, policy=False)
    p.add_argument("--algo", required=True, help="ppo or trpo")
    p.add_argument("--steps", type=_positive_int, help="environment steps (default: the hyper-parameter file's)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    p.add_argument("--envs", type=_positive_int, help="parallel environments (default: the hyper-parameter file's)")
    p.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    p.add_argument("--run-dir", help="run folder (default: .cache/training/BACKEND_TASK_ALGO_sSEED)")
    p.add_argument("--add-to-zoo", action="store_true", help="copy the result into the zoo and its manifest")
    p.add_argument("--note", default="", help="note for the manifest row")
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("zoo", help="the shipped trained policies and their measured success")
    p.add_argument("--json", action="store_true", help="print the manifest as JSON")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown (the README's zoo table)")
    p.add_argument("--reevaluate", metavar="BACKEND:TASK:ALGO",
                   help="evaluate this zoo policy again (after a change of its backend) and rewrite its row")
    p.add_argument("--note", default="", help="with --reevaluate: the row's new note (say why)")
    p.add_argument("--replay", metavar="ROWS",
                   help="rerun recorded evaluation episodes and compare them with the manifest within the backend's "
                        "cross-machine tolerance: all, a BACKEND, or BACKEND:TASK:ALGO; exit status 1 if any disagrees")
    p.add_argument("--episodes", type=int, default=100, help="with --replay: the first N of each row's 100 episodes")
    p.set_defaults(func=_cmd_zoo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (UnknownNameError, BackendNotInstalledError, UsageError, PolicyFileError, InputFileError) as err:
        print(f"mortar-bench: error: {err}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
