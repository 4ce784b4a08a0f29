"""Why the neural coupling term alone still touches held-out obstacles (JSON lines).

On the default workspace demonstration set (every 5th obstacle trial held out, as
``bench_coupling_families.py``):

* ``neural_fit_ceiling``: the network fitted to the demonstrated samples only (no
  corrective iterations), for several sizes and epoch counts: the weighted kappa MSE on
  the training and on the held-out trials against the targets' weighted variance. A
  held-out error no larger than the training one, whatever the size, says the rest is
  not capacity: the inputs do not determine the target.
* ``neural_kappa_beyond_bound``: the share of the targets' energy (weighted as the fit
  weighs it) that lies beyond a curvature bound ``kappa_max``.
* ``neural_alone_by_mode_margin`` / ``neural_alone_by_detour``: the shipped default
  model alone (barrier off), per held-out trial and per 4th training trial, binned by
  the demonstrator's own decision (``learning.workspace_demos``): the margin between its
  cheapest detour and the next one (over, left or right), and the size of the detour.
* ``--variants``: ``neural_variant``, the default learning options with more epochs or a
  looser curvature bound, learnt again and judged alone on the held-out trials.
* ``--output-gains G ...``: ``neural_output_gain``, the shipped default model alone with its
  network's output multiplied by each ``G`` (its last, linear layer scaled: a term that is right
  in direction and too small everywhere would stop touching), per held-out trial and per 4th
  training trial: the trials touched (their indices, and the demonstrator's decision for each: the
  margin to its next detour and the detour's size), the half-clearance share, NMSE and overhead.

    .venv/bin/python bench/bench_coupling_diagnosis.py [--variants] [--output-gains 1 1.5 2]
                                                       [--extra-demo-seeds 1 2 3]
"""
import argparse
import time
from dataclasses import replace

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.coupling.model_files import load_model_file, default_model_path
from dmp_obstacle_avoidance.coupling.neural import NeuralConfig, obstacle_inputs
from dmp_obstacle_avoidance.dmp import derivatives
from dmp_obstacle_avoidance.learning.coupling_fit import baseline_dmp, coupling_targets
from dmp_obstacle_avoidance.learning.default_model import LEARN_OPTIONS, learn_default
from dmp_obstacle_avoidance.learning.demonstrations import DemoSet
from dmp_obstacle_avoidance.learning.held_out import unroll_trials
from dmp_obstacle_avoidance.learning.neural_fit import NetworkFit, Samples, learn_neural_coupling
from dmp_obstacle_avoidance.learning.workspace_demos import (OVER_PREFERENCE, SAMPLES_ALONG, detour_directions,
                                                             generate_workspace_trials, required_shift)
from bench_coupling_families import demo_set, figures

SIZES = (([64, 64], 30), ([64, 64], 100), ([128, 128], 60), ([256, 256], 60))
MARGIN_BINS = ((0.0, 0.02), (0.02, 0.05), (0.05, np.inf))
DETOUR_BINS = ((0.0, 0.08), (0.08, 0.11), (0.11, np.inf))


def demonstrated_samples(dmp, trials, config):
    """The fit's samples (inputs, kappa, weights) of the demonstrations alone, on the grown obstacles."""
    samples = Samples()
    for trial in trials:
        if len(trial.obstacles) == 1:
            tt = coupling_targets(dmp, trial)
            samples.add(config, tt.y, tt.yd, tt.target, tt)
    return samples.arrays()


def fit_ceiling(dmp, train, held, inflation):
    config = NeuralConfig().validate()
    X, K, W = demonstrated_samples(dmp, train.grown(inflation).with_obstacles(), config)
    Xh, Kh, Wh = demonstrated_samples(dmp, held.grown(inflation).with_obstacles(), config)
    variance = float(np.sum(np.average((K - np.average(K, axis=0, weights=W)) ** 2, axis=0, weights=W)))
    for hidden, epochs in SIZES:
        fit = NetworkFit(NeuralConfig(hidden=hidden).validate(), seed=0, epochs=epochs)
        begin = time.perf_counter()
        train_mse = fit.fit(X, K, W)
        residual = fit.network()(Xh) - Kh
        held_mse = float(np.average((residual * residual).sum(axis=1), weights=Wh))
        emit("neural_fit_ceiling", hidden=hidden, epochs=epochs, samples=len(X),
             target_weighted_variance=round(variance, 1), train_mse=round(train_mse, 1),
             held_out_mse=round(held_mse, 1), train_explained=round(1.0 - train_mse / variance, 3),
             fit_seconds=round(time.perf_counter() - begin, 1))


def beyond_bound(dmp, train, inflation):
    """Weighted target energy beyond ``|kappa| = bound`` per local axis (y, z, x), and the share of
    the lateral excess that lies in the first and last 15 % of the reach's time."""
    config = NeuralConfig().validate()
    kappa, weight, phase = [], [], []
    for trial in train.grown(inflation).with_obstacles():
        tt = coupling_targets(dmp, trial)
        _, scale, ay, az, ax = obstacle_inputs(config, tt.y, tt.yd, trial.obstacles[0], tt.goal, tt.tau)
        keep = scale > 0.0
        kappa.append(np.column_stack([np.einsum("ij,ij->i", tt.target[keep], a[keep]) for a in (ay, az, ax)])
                     / scale[keep][:, None])
        weight.append(scale[keep] ** 2)
        phase.append((tt.t[keep] - tt.t[0]) / (tt.t[-1] - tt.t[0]))
    K, W, P = np.vstack(kappa), np.concatenate(weight), np.concatenate(phase)
    energy = (W[:, None] * K * K).sum(axis=0)
    ends = (P < 0.15) | (P > 0.85)
    for bound in (20.0, 40.0, 100.0):
        excess = W[:, None] * np.clip(np.abs(K) - bound, 0.0, None) ** 2
        lateral = excess[:, :2].sum(axis=1)
        emit("neural_kappa_beyond_bound", kappa_max=bound,
             energy_share_y_z_x=[round(float(v), 3) for v in excess.sum(axis=0) / energy],
             sample_share=round(float(np.mean(np.any(np.abs(K) > bound, axis=1))), 3),
             lateral_excess_in_first_and_last_15pct=round(float(lateral[ends].sum() / lateral.sum()), 3))


def decision(trial):
    """The demonstrator's ``(margin, detour)``: its cheapest detour's size and how much
    dearer the next one is, with the clearance it kept (``workspace_demos.avoidance_vias``)."""
    obstacle = trial.obstacles[0]
    y = derivatives(trial.t, trial.y)[0]
    clearance = float(obstacle.signed_distance(y).min())
    points = y[0] + np.outer(np.linspace(0.0, 1.0, SAMPLES_ALONG), y[-1] - y[0])
    costs = sorted(float(required_shift(obstacle, points, direction, clearance).max())
                   + (0.0 if mode == "over" else OVER_PREFERENCE)
                   for mode, direction in detour_directions(y[0], y[-1]).items())
    return costs[1] - costs[0], costs[0], clearance


def by_decision(split, trials, model, dmp):
    runs = unroll_trials(trials, model, dmp, replace(ControllerConfig(), barrier=False))
    rows = np.array([decision(trial) + (run.min_clearance,) for trial, run in zip(trials, runs)])
    margin, detour, demonstrated, reached = rows.T
    kept_clear = demonstrated > 0.0
    for name, values, bins in (("neural_alone_by_mode_margin", margin, MARGIN_BINS),
                               ("neural_alone_by_detour", detour, DETOUR_BINS)):
        for lo, hi in bins:
            inside = (values >= lo) & ((values < hi) | np.isinf(hi)) & kept_clear  # no second detour: inf
            emit(name, trials_from=split, from_m=lo, to_m=None if np.isinf(hi) else hi, trials=int(inside.sum()),
                 touched=int(np.sum(inside & (reached <= 0.0))),
                 half_clearance_share=round(float(np.mean(reached[inside] >= 0.5 * demonstrated[inside])), 2)
                 if inside.any() else None)


def variants(train, held):
    """The default options, and with one change each: learnt, then alone on the held-out trials."""
    options = {k: v for k, v in LEARN_OPTIONS.items() if k not in ("model", "hidden")}
    trials = held.with_obstacles()
    demonstrated = np.array([float(t.obstacles[0].signed_distance(derivatives(t.t, t.y)[0]).min()) for t in trials])
    for name, config, extra in (("default options", {}, {}), ("epochs 60 / 20", {}, {"epochs": 60, "later_epochs": 20}),
                                ("curvature_max 100", {"curvature_max": 100.0}, {})):
        begin = time.perf_counter()
        dmp, model, _ = learn_neural_coupling(train, NeuralConfig(hidden=LEARN_OPTIONS["hidden"], **config),
                                              **options, **extra)
        seconds = time.perf_counter() - begin
        runs = unroll_trials(trials, model, dmp, replace(ControllerConfig(), barrier=False))
        reached = np.array([run.min_clearance for run in runs])
        kept = demonstrated > 0.0
        emit("neural_variant", variant=name, learn_seconds=round(seconds, 1),
             touched=int(np.sum(kept & (reached <= 0.0))), of=int(kept.sum()),
             half_clearance_share=round(float(np.mean(reached[kept] >= 0.5 * demonstrated[kept])), 3),
             nmse_median=[round(float(v), 4) for v in np.median([run.nmse for run in runs], axis=0)])


def output_gains(train, held, model, dmp, gains):
    """The model alone (barrier off) with its network's output times each gain."""
    last_weights, last_bias = model.network.weights[-1].copy(), model.network.biases[-1].copy()
    alone = replace(ControllerConfig(), barrier=False)
    try:
        for gain in gains:
            model.network.weights[-1], model.network.biases[-1] = gain * last_weights, gain * last_bias
            for split, trials in (("held_out", held.with_obstacles()), ("training_every_4th", train.with_obstacles()[::4])):
                row = figures(trials, model, dmp, alone)
                decisions = [decision(trials[i]) for i in row["touched_trials"]]  # (margin, detour, clearance)
                emit("neural_output_gain", gain=gain, trials_from=split, trials=len(trials),
                     touched=row["touched_trials"], touched_mode_margin_cm=[round(100 * m, 1) for m, _, _ in decisions],
                     touched_detour_cm=[round(100 * d, 1) for _, d, _ in decisions],
                     half_clearance_share=row["half_clearance_share"], nmse_median=row["nmse_median"],
                     overhead_pct_median=row["overhead_pct_median"])
    finally:
        model.network.weights[-1], model.network.biases[-1] = last_weights, last_bias


def more_demonstrations(train, held, seeds):
    """Learnt on ``train`` plus the workspace sets of ``seeds``, judged on ``held``."""
    trials = list(train.trials)
    for seed in seeds:
        trials += [replace(trial, file=f"seed{seed}_{trial.file}")
                   for trial in generate_workspace_trials(seed=seed, n_subjects=4, scenes_per_subject=60)]
    larger = DemoSet(trials, train.root)
    begin = time.perf_counter()
    dmp, model = learn_default(larger, options=LEARN_OPTIONS)
    seconds = time.perf_counter() - begin
    alone = replace(ControllerConfig(), barrier=False)
    rows = {split: figures(judged, model, dmp, alone)
            for split, judged in (("held_out", held.with_obstacles()), ("training_every_4th", train.with_obstacles()[::4]))}
    shipped = figures(held.with_obstacles(), model, dmp, ControllerConfig())
    emit("neural_more_demonstrations", extra_seeds=list(seeds), training_trials=len(larger.with_obstacles()),
         learn_seconds=round(seconds, 1),
         **{f"alone_{split}": {k: row[k] for k in ("touched_of_kept_clear", "half_clearance_share", "nmse_median",
                                                  "overhead_pct_median")} for split, row in rows.items()},
         shipped_held_out={k: shipped[k] for k in ("nmse_median", "overhead_pct_median", "goal_misses")})


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", action="store_true", help="also learn and judge the variants (~10 min)")
    parser.add_argument("--output-gains", type=float, nargs="+", default=None, metavar="G",
                        help="only the shipped model alone with its network's output times each G")
    parser.add_argument("--extra-demo-seeds", type=int, nargs="+", default=None, metavar="S",
                        help="only: learn with the workspace sets of these seeds added to the training trials")
    args = parser.parse_args()
    if args.extra_demo_seeds:
        train, held = demo_set("workspace").split(5)
        more_demonstrations(train, held, args.extra_demo_seeds)
        return
    if args.output_gains:
        train, held = demo_set("workspace").split(5)
        dmp_file, model = load_model_file(default_model_path(), family="neural")
        output_gains(train, held, model, dmp_file, args.output_gains)
        return
    train, held = demo_set("workspace").split(5)
    inflation = LEARN_OPTIONS["obstacle_inflation"]
    dmp_file, model = load_model_file(default_model_path(), family="neural")
    dmp = baseline_dmp(train)
    beyond_bound(dmp, train, inflation)
    fit_ceiling(dmp, train, held, inflation)
    by_decision("held_out", held.with_obstacles(), model, dmp_file)
    by_decision("training_every_4th", train.with_obstacles()[::4], model, dmp_file)
    if args.variants:
        variants(train, held)


if __name__ == "__main__":
    main()
