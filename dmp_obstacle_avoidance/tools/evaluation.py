"""``dmp-oa evaluate``: a markdown report with the thesis' evaluation figures.

* Table 7.1 analogue: per axis w_min, w_max, MSE and active basis functions of
  ridge, ARD and the bounded fit on the demonstrated states of the set;
* fig. 7.5 analogue: target and fitted coupling term per axis on a held-out trial;
* fig. 7.8 analogue: the model unrolled against held-out demonstrations (3-D);
* fig. 7.9 analogue: one scene unrolled at several movement durations;
* per held-out trial: unrolled NMSE per axis, minimum clearance, goal error;
* the held-out trials through the controller the node runs (``learning.held_out``):
  NMSE per axis of the learnt model and of the hand-tuned eq. 5.1b term, with
  the collision barrier off and on.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dmp_obstacle_avoidance.learning.coupling_fit import (NormalEquations, baseline_dmp, coupling_targets, evaluate_trial, fit_weights,
                                training_data)
from dmp_obstacle_avoidance.compiled.coupling_term import CompiledCouplingTerm
from dmp_obstacle_avoidance.coupling.features import FeatureBasis
from dmp_obstacle_avoidance.coupling.unroll import unroll
from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError, DemoSet, load_demo_set
from dmp_obstacle_avoidance.coupling.model_files import load_model_file
from dmp_obstacle_avoidance.tools.plotting import draw_obstacle, pyplot, save_figure


def table_7_1(demo_set: DemoSet, basis, progress=None, held_out: DemoSet = None):
    """Rows (method, axis, w_min, w_max, train MSE, held-out MSE, active) of the three fits
    (eq. 5.4b ridge, ARD, bounded), on the demonstrated states; the held-out MSE is the same
    weights on the held-out trials' targets (NaN without them)."""
    dmp = baseline_dmp(demo_set)
    data = training_data(dmp, basis, demo_set.with_obstacles())
    equations = NormalEquations(basis.n_regressors)
    equations.add(data.scaled(), data.T)
    held = training_data(dmp, basis, held_out.with_obstacles()) if held_out is not None else None
    rows = []
    for method in ("ridge", "ard", "bounded"):
        if progress:
            progress(f"Table 7.1: fitting {method}")
        weights, reports = fit_weights(equations, method, progress=progress)
        for a, r in enumerate(reports):
            held_mse = float(np.mean((held.X / data.scale @ weights[a] - held.T[:, a]) ** 2)) if held else float("nan")
            rows.append((method, "xyz"[a], r.w_min, r.w_max, r.mse, held_mse, r.active))
    return rows


def controller_comparison(model_path, trials, values: dict, progress=None):
    """Markdown lines: the held-out trials through ``ReactiveController.tick`` with the
    controller parameters ``values`` -- the learnt model as the controller loads it
    and the hand-tuned term of the same parameters, each with the barrier off and on --
    and the per-trial rows of the learnt model with the barrier on."""
    from dataclasses import replace
    from dmp_obstacle_avoidance.learning.held_out import summarise, unroll_trials
    from dmp_obstacle_avoidance.ros.parameter_tables import controller_setup
    parameters, learnt, config = controller_setup(values, model_path)
    runs = {}
    for name, coupling in (("learnt", learnt.coupling), ("hand-tuned eq. 5.1b", parameters.hand_tuned())):
        for barrier in (False, True):
            if progress:
                progress(f"through the controller: {name}, barrier {'on' if barrier else 'off'}")
            runs[name, barrier] = unroll_trials(trials, coupling, learnt.dmp, replace(config, barrier=barrier))
    lines = ["## Held-out trials through the controller", "",
             f"Each held-out trial as a scene (its start, goal, duration and obstacle from t = 0) through "
             f"`ReactiveController.tick` at 1 kHz with a perfect tracker (`dmp-oa rollout`'s path) and the "
             f"controller parameters given (obstacle inflation {config.obstacle_inflation:g} m). Learnt: "
             f"{learnt.description}; hand-tuned: gamma {list(parameters.gamma)}. NMSE per axis against the "
             "demonstration over its duration; a collision is the controlled point inside the obstacle.", "",
             "| coupling | barrier | NMSE median x / y / z | NMSE p90 x / y / z | collisions | goal misses "
             "(>= 1 cm) | min clearance [mm] |", "|---|---|---|---|---|---|---|"]
    for (name, barrier), rs in runs.items():
        f = summarise(rs)
        lines.append(f"| {name} | {'on' if barrier else 'off'} | "
                     f"{' / '.join(f'{v:.3f}' for v in f['nmse_median'])} | "
                     f"{' / '.join(f'{v:.3f}' for v in f['nmse_p90'])} | {f['collisions']} of {f['trials']} | "
                     f"{f['goal_misses']} | {1000 * f['min_clearance']:.1f} |")
    lines += ["", "Per trial, learnt, barrier on:", "",
              "| trial | shape | NMSE x | NMSE y | NMSE z | min clearance [mm] | goal error [mm] |",
              "|---|---|---|---|---|---|---|"]
    for r in runs["learnt", True]:
        lines.append(f"| {r.trial.file} | {r.trial.obstacles[0].kind} | {r.nmse[0]:.3f} | {r.nmse[1]:.3f} | "
                     f"{r.nmse[2]:.3f} | {1000 * r.min_clearance:.1f} | {1000 * r.goal_error:.2f} |")
    return lines + [""], runs


def write_report(model_path, demos, out, shapes=None, progress=None, held_out_every: int = None,
                 controller_values: dict = None) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dmp, model = load_model_file(model_path)
    if held_out_every is None:  # the split `dmp-oa learn` kept out of training
        held_out_every = int(model.metadata.get("held_out_every", 5)) or 5
    demo_set = load_demo_set(demos).select_shapes(shapes)
    train, held = demo_set.split(held_out_every)
    if not held.trials:
        raise DemonstrationError("no held-out obstacle trials: the set is too small")
    plt = pyplot()
    lines = ["# Coupling model evaluation", "", f"Model: `{model_path}`  ",
             f"Demonstrations: `{demos}` ({len(demo_set.trials)} trials; every {held_out_every}th obstacle trial "
             f"held out: {len(held.trials)})  ", f"Model metadata: {model.describe()}", ""]

    basis = getattr(model, "basis", None) or FeatureBasis.default()  # a neural model has no basis: the default's
    rows = table_7_1(train, basis, progress, held_out=held)
    lines += ["## Table 7.1 analogue (fits on the demonstrated states)", "",
              f"Linear fits on the {'model' if hasattr(model, 'basis') else 'default'}'s feature basis.", "",
              "ARD: sequential evidence maximisation (Tipping & Faul 2003), converged when, after a noise "
              "update, no action raises the log evidence by 1e-3 nats per sample; bounded: ridge on "
              "ARD's selection.", "",
              "| method | axis | w_min | w_max | MSE | held-out MSE | active basis functions |",
              "|---|---|---|---|---|---|---|"]
    lines += [f"| {m} | {a} | {lo:.3g} | {hi:.3g} | {mse:.3g} | {held_mse:.3g} | {act} |"
              for m, a, lo, hi, mse, held_mse, act in rows]

    if progress:
        progress(f"unrolling {len(held.trials)} held-out trials")
    term = CompiledCouplingTerm(model)  # the kernel's arithmetic: a neural model's numpy step costs 1 ms
    results = [(trial, evaluate_trial(dmp, term, trial)) for trial in held.trials]
    lines += ["", "## Held-out trials, unrolled", "",
              "| trial | shape | NMSE x | NMSE y | NMSE z | min clearance [mm] | goal error [mm] | diverged |",
              "|---|---|---|---|---|---|---|---|"]
    for trial, r in results:
        lines.append(f"| {trial.file} | {trial.obstacles[0].kind} | {r.nmse[0]:.3f} | {r.nmse[1]:.3f} | "
                     f"{r.nmse[2]:.3f} | {1000 * r.min_clearance:.1f} | {1000 * r.goal_error:.2f} | {r.diverged} |")
    nmse = np.array([r.nmse for _, r in results])
    collisions = sum(r.min_clearance < 0 for _, r in results)
    lines += ["", f"Median NMSE per axis {np.round(np.median(nmse, axis=0), 3).tolist()}, "
              f"max {np.round(nmse.max(axis=0), 3).tolist()}; {collisions} of {len(results)} collide; "
              f"{sum(r.diverged for _, r in results)} diverge.", ""]

    if controller_values is None:
        from dmp_obstacle_avoidance.common.parameters import defaults
        from dmp_obstacle_avoidance.ros.parameter_tables import CONTROLLER
        controller_values = defaults(CONTROLLER)
    section, _ = controller_comparison(model_path, held.trials, controller_values, progress)
    lines += section

    # fig. 7.5: target vs fit on one held-out trial
    trial = held.trials[0]
    tt = coupling_targets(dmp, trial)
    fit = model.raw_batch(tt.y, tt.yd, trial.obstacles, goal=tt.goal, tau=tt.tau)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    for j, ax in enumerate(axes):
        ax.plot(tt.t, tt.target[:, j], lw=1, label="target")
        ax.plot(tt.t, fit[:, j], lw=1.5, label="model")
        ax.set_title(f"dimension {'xyz'[j]}")
        ax.set_xlabel("t [s]")
    axes[0].legend()
    fig.tight_layout()
    save_figure(fig, out / "fit_vs_target.png", dpi=100)

    # fig. 7.8: unrolled vs held-out demonstrations, one panel per shape
    kinds = sorted({t.obstacles[0].kind for t in held.trials})
    fig = plt.figure(figsize=(5 * len(kinds), 4.5))
    for i, kind in enumerate(kinds):
        ax = fig.add_subplot(1, len(kinds), i + 1, projection="3d")
        chosen = [(t, r) for t, r in results if t.obstacles[0].kind == kind][:3]
        for t, r in chosen:
            ax.plot(*t.y.T, color="0.6", lw=2)
            ax.plot(*r.y.T, color="tab:red", lw=1.2)
            nominal = dmp.rollout(dt=0.004, y0=r.y[0], goal=t.y[-1], tau=t.duration)
            ax.plot(*nominal.y.T, color="tab:blue", lw=0.8)
        draw_obstacle(ax, chosen[0][0].obstacles[0])
        ax.set_title(f"{kind}: demo (grey), DMP (blue), with coupling (red)", fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "unrolled_vs_demos.png", dpi=100)

    # fig. 7.9: one scene at several durations
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    start, goal, obstacles = trial.y[0], trial.y[-1], trial.obstacles
    lines += ["## Several durations (fig. 7.9)", "", "| tau [s] | min clearance [mm] | goal error [mm] |", "|---|---|---|"]
    from dmp_obstacle_avoidance.geometry.shapes import min_signed_distance
    for factor in (0.6, 0.8, 1.0, 1.3, 1.6):
        tau = factor * trial.duration
        traj = unroll(dmp, term, start, goal, tau, obstacles, dt=0.002)
        ax.plot(*traj.y.T, lw=1.2, label=f"tau {tau:.2f} s")
        lines.append(f"| {tau:.2f} | {1000 * min_signed_distance(obstacles, traj.y).min():.1f} | "
                     f"{1000 * np.linalg.norm(traj.y[-1] - goal):.2f} |")
    draw_obstacle(ax, obstacles[0])
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "durations.png", dpi=100)
    lines += ["", "![fit](fit_vs_target.png)", "", "![unrolled](unrolled_vs_demos.png)", "",
              "![durations](durations.png)", ""]
    report = out / "report.md"
    report.write_text("\n".join(lines))
    return report
