"""The coupling term's families on held-out demonstrations (JSON lines).

For a demonstration set (default: the default workspace set, every 5th obstacle trial
held out; ``--demos fig7_3``: ``dmp-oa generate-demos --layout fig7_3 --mixed-modes --subjects 1``,
a second demonstrator), learn the linear model (``default_model.LINEAR_OPTIONS``) and the
neural one (the default model's ``LEARN_OPTIONS``), each on the obstacles grown by the
controller's inflation and on the true ones, then unroll every held-out trial, and
every 4th training trial, through ``ReactiveController.tick`` (``learning.held_out``):

* the learnt term alone (barrier off): trials touched that the demonstration kept clear,
  the share whose minimum clearance is at least half the demonstrated one, NMSE;
* through the shipped controller (barrier and arm points on, the term clamped at the shipped
  ``coupling_max``, as the node loads a model file): NMSE of the executed path, the same with the
  clamp at 100 m/s^2 (``shipped_clamp_100``), and with the barrier for the tool alone (``arm_rows``
  off: what the links' rows change);
* beside them, the hand-tuned eq. 5.1b term and the barrier with no coupling;
* every executed path's overhead (its length over the obstacle-free path's, the model's DMP from
  the trial's start to its goal in its duration), beside the demonstration's own: what a term that
  reproduced the demonstrations would give ``bench_avoidance``'s overhead figure;
* the neural model's held-out trials through the shipped controller: the modelled arm's least
  link clearance at the start posture (a link inside: no arm can follow that demonstration) and
  along the executed path, and the executed path's NMSE over the trials the arm starts clear of.

    .venv/bin/python bench/bench_coupling_families.py [--demos workspace|fig7_3]
"""
import argparse
import copy
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.dmp import derivatives
from dmp_obstacle_avoidance.geometry.scenes import Scene
from dmp_obstacle_avoidance.geometry.shapes import min_signed_distance
from dmp_obstacle_avoidance.learning.coupling_fit import baseline_dmp, coupling_targets
from dmp_obstacle_avoidance.learning.default_model import (DEMO_OPTIONS, LEARN_OPTIONS, LINEAR_OPTIONS, default_demos_dir,
                                                           learn_default)
from dmp_obstacle_avoidance.learning.demonstrations import load_demo_set
from dmp_obstacle_avoidance.learning.held_out import trial_scene, unroll_trials


#: no coupling: every gain zero (``coupling=None`` would give the controller's hand-tuned default)
BARRIER_ONLY = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))


def demo_set(which: str):
    if which == "workspace":
        folder = default_demos_dir()
        if not (folder / "manifest.yaml").is_file():
            from dmp_obstacle_avoidance.learning.workspace_demos import generate_workspace_demo_set
            generate_workspace_demo_set(folder, **DEMO_OPTIONS)
        return load_demo_set(folder)
    from dmp_obstacle_avoidance.learning.generator import generate_demo_set
    folder = Path(tempfile.mkdtemp()) / "fig7_3"
    return load_demo_set(generate_demo_set(folder, seed=0, n_subjects=1, mixed_modes=True))


def path_length(y) -> float:
    return float(np.linalg.norm(np.diff(y, axis=0), axis=1).sum())


_FREE_LENGTHS = {}   # (id(trial), id(dmp)) -> (trial, dmp, length): holding both keeps their ids unique


def obstacle_free_length(trial, dmp) -> float:
    """The length of the path the DMP takes from the trial's start to its goal in its duration with
    no obstacle (``bench_avoidance``'s nominal path)."""
    key = (id(trial), id(dmp))
    if key not in _FREE_LENGTHS:
        scene = trial_scene(trial)
        free = Scene(scene.start, scene.goal, scene.duration, [], name="obstacle-free")
        run = rollout_scene(free, BARRIER_ONLY, dmp, ControllerConfig(barrier=False), settle=0.0)
        _FREE_LENGTHS[key] = (trial, dmp, path_length(run.y))
    return _FREE_LENGTHS[key][2]


def overheads(runs, dmp) -> np.ndarray:
    """Per run, the executed path's length over the obstacle-free path's, less 1."""
    return np.array([path_length(r.y) / obstacle_free_length(r.trial, dmp) - 1.0 for r in runs])


def demonstrated_overheads(trials, dmp) -> np.ndarray:
    return np.array([path_length(derivatives(t.t, t.y)[0]) / obstacle_free_length(t, dmp) - 1.0 for t in trials])


#: the coupling filter of the rows beside the shipped clamp, and of the hand-tuned term alone
CLAMP_100 = CouplingParameters(coupling_max=100.0)


def with_clamp(model, parameters: CouplingParameters):
    """``model`` with the coupling filter of ``parameters`` (clamp, projection), as the controller
    loads a model file (``load_model_file(path, parameters.safety())``)."""
    clamped = copy.copy(model)
    clamped.safety = parameters.safety()
    return clamped


def figures(trials, coupling, dmp, config):
    """The figures of ``trials`` unrolled through ``config``."""
    return run_figures(unroll_trials(trials, coupling, dmp, config), dmp)


def run_figures(runs, dmp):
    """The figures of unrolled trials (``learning.held_out.unroll_trials``)."""
    overhead = 100 * overheads(runs, dmp)
    demo = np.array([float(min_signed_distance(r.trial.obstacles, derivatives(r.trial.t, r.trial.y)[0]).min())
                     for r in runs])
    clearance = np.array([r.min_clearance for r in runs])
    kept_clear = demo > 0
    nmse = np.array([r.nmse for r in runs])
    shapes = np.array([r.trial.obstacles[0].kind for r in runs])
    by_shape = {kind: [round(float(v), 4) for v in np.median(nmse[shapes == kind], axis=0)]
                for kind in sorted(set(shapes))}
    touched = np.flatnonzero((clearance <= 0) & kept_clear)
    return {"trials": len(runs), "touched_of_kept_clear": len(touched), "touched_trials": touched.tolist(),
            "kept_clear": int(kept_clear.sum()),
            "half_clearance_share": round(float(np.mean(clearance[kept_clear] >= 0.5 * demo[kept_clear])), 3),
            "clearance_median_mm": round(1000 * float(np.median(clearance)), 1),
            "demo_clearance_median_mm": round(1000 * float(np.median(demo)), 1),
            "nmse_median": [round(float(v), 4) for v in np.median(nmse, axis=0)],
            "nmse_median_by_shape": by_shape,
            "overhead_pct_median": round(float(np.median(overhead)), 2),
            "overhead_pct_p90": round(float(np.percentile(overhead, 90)), 2),
            "goal_misses": int(sum(r.goal_error >= 0.01 for r in runs))}


def arm_clearances(demos: str, trials, coupling, dmp, config):
    """Through ``config`` (arm_rows on), per held-out trial: the modelled arm's least link clearance
    at the start posture and along the executed path (coal's link shapes, every 10 ms)."""
    from dmp_obstacle_avoidance.arm.measured_arm import measured_arm
    from dmp_obstacle_avoidance.learning.coupling_fit import unrolled_nmse
    arm = measured_arm(config.robot_description, config.urdf_path, config.end_effector_frame, config.tool_offset)
    at_start, along, nmse = [], [], []
    for trial in trials:
        y_demo = derivatives(trial.t, trial.y)[0]
        run = rollout_scene(trial_scene(trial, y_demo), coupling, dmp, config)
        nmse.append(unrolled_nmse(run.t, run.y, trial.t, y_demo, trial.duration))
        clearances = []
        for q in run.q[::10]:
            arm.update(q)
            clearances.append(float(arm.link_clearances(trial.obstacles).min()))
        at_start.append(clearances[0])
        along.append(min(clearances))
    at_start, along = np.array(at_start), np.array(along)
    inside = at_start <= 0.0
    emit("coupling_family_arm", demos=demos, trials=len(trials), arm_inside_at_start=np.flatnonzero(inside).tolist(),
         inside_depth_mm=[round(-1000 * float(d), 1) for d in at_start[inside]],
         others_within_10_mm=int(np.sum(~inside & (along <= 0.01))), others=int(np.sum(~inside)),
         others_least_clearance_mm=[round(1000 * float(d), 1) for d in np.sort(along[~inside])[:5]],
         others_nmse_median=[round(float(v), 4) for v in np.median(np.array(nmse)[~inside], axis=0)])


def target_shares(demos: str, train):
    """How much of the coupling targets' energy lies along the demonstrated motion (what an
    orthogonal term cannot give), over all training trials, per shape and in all."""
    dmp = baseline_dmp(train)
    along, total = {}, {}
    for trial in train.with_obstacles():
        tt = coupling_targets(dmp, trial)
        direction = tt.yd / np.maximum(np.linalg.norm(tt.yd, axis=1), 1e-9)[:, None]
        kind = trial.obstacles[0].kind
        along[kind] = along.get(kind, 0.0) + float(np.sum(np.einsum("ij,ij->i", tt.target, direction) ** 2))
        total[kind] = total.get(kind, 0.0) + float(np.sum(tt.target ** 2))
    emit("coupling_target_along_motion", demos=demos, share=round(sum(along.values()) / sum(total.values()), 3),
         by_shape={k: round(along[k] / total[k], 3) for k in sorted(total)})


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", choices=["workspace", "fig7_3"], default="workspace")
    parser.add_argument("--targets-only", action="store_true", help="only the targets' share along the motion")
    args = parser.parse_args()
    train, held = demo_set(args.demos).split(5)
    target_shares(args.demos, train)
    if args.targets_only:
        return
    models = {}
    variants = {"linear": LINEAR_OPTIONS, "neural": LEARN_OPTIONS,
                "linear, true obstacles": {**LINEAR_OPTIONS, "obstacle_inflation": 0.0},
                "neural, true obstacles": {**LEARN_OPTIONS, "obstacle_inflation": 0.0}}
    for name, options in variants.items():
        begin = time.perf_counter()
        dmp, model = learn_default(train, options=options)
        models[name] = (model, time.perf_counter() - begin)
    shipped = ControllerConfig()
    alone = replace(shipped, barrier=False)
    tool_alone = replace(shipped, arm_rows=False)  # the barrier for the tool, not for the arm's links
    hand = CouplingParameters().hand_tuned()
    sets = {"held_out": held.with_obstacles(), "training_every_4th": train.with_obstacles()[::4]}
    for name, (model, seconds) in models.items():
        # alone: the clamp the model was learnt with; through the controller: the controller's coupling_max
        # (as the node loads a model file), and beside it the clamp at 100 m/s^2
        clamped, at_100 = with_clamp(model, CouplingParameters()), with_clamp(model, CLAMP_100)
        for split, trials in sets.items():
            emit("coupling_family", demos=args.demos, model=name, trials_from=split, learn_seconds=round(seconds, 1),
                 learnt_clamp=model.safety.max_norm, shipped_clamp=clamped.safety.max_norm,
                 alone=figures(trials, model, dmp, alone), shipped=figures(trials, clamped, dmp, shipped),
                 shipped_clamp_100=figures(trials, at_100, dmp, shipped),
                 shipped_tool_alone=figures(trials, clamped, dmp, tool_alone))
    arm_clearances(args.demos, sets["held_out"], with_clamp(models["neural"][0], CouplingParameters()), dmp, shipped)
    hand_alone = CLAMP_100.hand_tuned()
    emit("coupling_family", demos=args.demos, model="hand_tuned", trials_from="held_out",
         alone=figures(sets["held_out"], hand_alone, dmp, alone), shipped=figures(sets["held_out"], hand, dmp, shipped))
    barrier_runs = unroll_trials(sets["held_out"], BARRIER_ONLY, dmp, shipped)
    emit("coupling_family", demos=args.demos, model="barrier_only", trials_from="held_out", alone=None,
         shipped=run_figures(barrier_runs, dmp),
         shipped_tool_alone=figures(sets["held_out"], BARRIER_ONLY, dmp, tool_alone))
    # a term that reproduced every demonstration would execute the demonstrated paths
    demonstrated = 100 * demonstrated_overheads(sets["held_out"], dmp)
    barrier_overhead = 100 * overheads(barrier_runs, dmp)
    longer = demonstrated - barrier_overhead
    emit("coupling_family_demonstrated_overhead", demos=args.demos, trials=len(demonstrated),
         overhead_pct_median=round(float(np.median(demonstrated)), 2),
         overhead_pct_p90=round(float(np.percentile(demonstrated, 90)), 2),
         barrier_only_overhead_pct_median=round(float(np.median(barrier_overhead)), 2),
         demonstration_minus_barrier_only_pct_median=round(float(np.median(longer)), 2),
         share_demonstration_longer=round(float(np.mean(longer > 0)), 3))


if __name__ == "__main__":
    main()
