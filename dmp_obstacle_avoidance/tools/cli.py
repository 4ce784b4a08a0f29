"""The ``dmp-oa`` command line.

* ``demo``: the whole system (``make demo``): ensure the default model, start
  ``iiwa_sim``, ``dmp_controller`` and ``obstacle_scenario`` as processes, run a
  scenario (``--scenario``, ``--all``), record it, print the outcome, write
  ``out/demo/<scenario>/`` (report.md, path.png, clearance.png, a rosbag2).
  ``--offline``: no ROS, a DMP from the bundled demonstration unrolled past a
  sphere (hand-tuned eq. 5.1b and the Pastor term), plots to ``out/demo/offline``.
* ``generate-demos``: a human-like demonstration set (random workspace scenes, or the fig. 7.3 set-up).
* ``learn``: baseline DMP + coupling model from a demonstration set -> ``.npz``.
* ``make-model``: rebuild the default model (``config/models/default_model.npz``).
* ``evaluate``: the Table 7.1 analogue, fit and unrolling plots, per-trial metrics.
* ``rollout``: scenes through ``ReactiveController.tick`` (the node's tick) -> ``DIR/<scene>.csv``.
* ``simulate``: scenes through the controller and the arm simulator in simulated time -> ``DIR/<scene>.csv``.
  ``rollout`` and ``simulate`` take ``--jobs N`` and ``--ray [ADDRESS]`` (tools.scale_out).
* ``import-bag``: append a rosbag2 recording of a demonstration to a set.
* ``ros-api``: every node's topics, services and parameters (docs/ros_api.md).
* ``params``: the nodes' parameter tables (``--markdown``: docs/parameters.md; ``NODE --yaml``: config/<node>.yaml).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dmp_obstacle_avoidance.closed_loop.busy_machine import SUMMARY as BUSY_SUMMARY
from dmp_obstacle_avoidance.common.paths import config_path


class CliError(Exception):
    """A user-facing error: printed without a traceback, exit code 2."""


def load_trajectory_csv(path: Path):
    """A ``t,x,y,z`` CSV (DESIGN.md section 3) as ``(t (T,), y (T, 3))``."""
    path = Path(path)
    if not path.is_file():
        raise CliError(f"{path}: no such file")
    with open(path) as fh:
        header = fh.readline().strip().replace(" ", "")
    if header != "t,x,y,z":
        raise CliError(f"{path}:1: header must be 't,x,y,z', got {header!r}")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise CliError(f"{path}: {exc}") from None
    if data.shape[1] != 4:
        raise CliError(f"{path}: expected 4 columns, got {data.shape[1]}")
    return data[:, 0], data[:, 1:]


def cmd_demo(args) -> int:
    """The whole system on one scenario (or ``--all``); ``--offline``: no ROS."""
    if args.offline:
        return cmd_offline_demo(args)
    from dmp_obstacle_avoidance.learning.default_model import ensure_default_model
    from dmp_obstacle_avoidance.geometry.scenes import scenario_path, shipped_scenarios
    from dmp_obstacle_avoidance.tools.system_run import SystemRunError, run_scenario
    names = shipped_scenarios() if args.all else [args.scenario]
    for name in names:
        try:
            scenario_path(name)  # an unknown name fails before anything starts
        except ValueError as exc:
            raise CliError(str(exc)) from None
    if args.coupling == "learnt":
        print(f"Default model: {ensure_default_model(progress=_progress)}")
    rows = []
    for name in names:
        out = Path(args.out or "out/demo") / Path(name).stem
        try:
            result = run_scenario(name, out, coupling=args.coupling, bag=not args.no_bag, progress=_progress,
                                  timeout=args.timeout, bridge=args.bridge, camera=args.camera)
        except SystemRunError as exc:
            print(f"dmp-oa demo: {name}: {exc}", file=sys.stderr)
            return 1
        row = result.summary_row()
        rows.append(row)
        print(f"{row['scenario']}: {'reached the goal' if result.success else 'FAILED'} -- goal error "
              f"{row['goal_error_mm']} mm, min arm clearance {row['min_clearance_mm']} mm, contacts "
              f"{row['contacts']}, reached after {row['reached_s']} s; controller {row['rate_hz']} Hz, "
              f"p99 period {row['period_p99_ms']} ms, {row['missed_ticks']} missed ticks, "
              f"{row['stale_events']} stale-state pauses (during the movement)")
        print(f"  wrote {out / 'report.md'}, path.png, clearance.png" + ("" if args.no_bag else ", bag/"))
    if len(rows) > 1:
        print(f"\n{'scenario':<20} {'ok':<4} {'goal err mm':>11} {'clearance mm':>12} {'contacts':>8} "
              f"{'reached s':>9} {'p99 ms':>7}")
        for r in rows:
            print(f"{r['scenario']:<20} {'yes' if r['success'] else 'NO':<4} {r['goal_error_mm']:>11} "
                  f"{str(r['min_clearance_mm']):>12} {r['contacts']:>8} {str(r['reached_s']):>9} "
                  f"{str(r['period_p99_ms']):>7}")
    return 0 if all(r["success"] for r in rows) else 1


def cmd_offline_demo(args) -> int:
    from dmp_obstacle_avoidance.coupling import CouplingModel, steering_term
    from dmp_obstacle_avoidance.dmp import DMP
    from dmp_obstacle_avoidance.geometry.shapes import Sphere, min_signed_distance
    from dmp_obstacle_avoidance.tools import plotting

    demo_file = Path(args.demo) if args.demo else config_path("demos", "reach_bump.csv")
    t, y = load_trajectory_csv(demo_file)
    dmp = DMP(n_dims=3, n_basis=50).fit(t, y)
    nominal = dmp.rollout(dt=0.001)
    demo_on_grid = np.column_stack([np.interp(nominal.t, t - t[0], y[:, j]) for j in range(3)])
    amplitude = float(np.linalg.norm(y[-1] - y[0]))
    rmse = float(np.sqrt(np.mean(np.sum((nominal.y - demo_on_grid) ** 2, axis=1))))
    print(f"DMP learnt from {demo_file.name}: {len(t)} samples, {t[-1] - t[0]:.2f} s, amplitude {amplitude:.3f} m")
    print(f"  reproduction RMSE {rmse * 1000:.2f} mm ({100 * rmse / amplitude:.2f} % of amplitude), "
          f"final error {1000 * np.linalg.norm(nominal.y[-1] - y[-1]):.2f} mm")

    # An obstacle half-way along the nominal path.
    centre = nominal.y[len(nominal.y) // 2] + np.array([0.0, 0.0, 0.01])
    sphere = Sphere(centre, args.radius)
    goal = dmp.goal
    duration = 3.0 * dmp.tau
    hand = CouplingModel.hand_tuned()
    runs = {
        "no coupling": dmp.rollout(duration=duration),
        "hand-tuned eq. 5.1b": dmp.rollout(duration=duration,
                                           coupling=lambda tt, yy, vv: hand(tt, yy, vv, [sphere], goal=goal)),
        "Pastor steering term": dmp.rollout(duration=duration,
                                            coupling=lambda tt, yy, vv: steering_term(yy, vv, sphere.center)),
    }
    print(f"Sphere r = {sphere.radius:.3f} m on the path at {np.round(centre, 3).tolist()}:")
    print(f"  {'coupling':<22} {'min clearance':>14} {'goal error':>11} {'peak |ydd|':>11}")
    summary = {}
    for name, traj in runs.items():
        clearance = float(min_signed_distance([sphere], traj.y).min())
        error = float(np.linalg.norm(traj.y[-1] - goal))
        peak = float(np.linalg.norm(traj.ydd, axis=1).max())
        summary[name] = (clearance, error, peak)
        verdict = "collides" if clearance < 0 else "avoids"
        print(f"  {name:<22} {clearance * 1000:>11.1f} mm {error * 1000:>8.2f} mm {peak:>7.2f} m/s2  {verdict}")

    out = Path(args.out or "out/demo/offline")
    out.mkdir(parents=True, exist_ok=True)
    plotting.plot_paths(out / "path.png", demo=y, runs={k: v.y for k, v in runs.items()},
                        obstacles=[sphere], title="DMP with obstacle-avoidance coupling (offline)")
    plotting.plot_clearance(out / "clearance.png",
                            {k: (v.t, min_signed_distance([sphere], v.y)) for k, v in runs.items()})
    print(f"Wrote {out / 'path.png'} and {out / 'clearance.png'}")
    failed = summary["hand-tuned eq. 5.1b"][0] <= 0 or summary["hand-tuned eq. 5.1b"][1] > 0.01
    return 1 if failed else 0


def _progress(message: str):
    print(f"  {message}", flush=True)


def cmd_generate_demos(args) -> int:
    from dmp_obstacle_avoidance.learning.generator import SHAPES, generate_demo_set
    from dmp_obstacle_avoidance.learning.workspace_demos import generate_workspace_demo_set
    from dmp_obstacle_avoidance.learning.demonstrations import load_demo_set
    shapes = args.shapes or list(SHAPES)
    if args.layout == "workspace":
        folder = generate_workspace_demo_set(args.out, seed=args.seed, n_subjects=args.subjects,
                                             scenes_per_subject=args.scenes, shapes=shapes)
    else:
        folder = generate_demo_set(args.out, seed=args.seed, n_subjects=args.subjects, shapes=shapes,
                                   repetitions=args.repetitions, mixed_modes=args.mixed_modes)
    demo_set = load_demo_set(folder)
    print(f"Wrote {len(demo_set.trials)} trials ({len(demo_set.baseline())} baseline, "
          f"{len(demo_set.with_obstacles())} with obstacles: {', '.join(shapes)}; {args.layout} layout) to {folder}")
    return 0


def cmd_learn(args) -> int:
    import time
    from dmp_obstacle_avoidance.learning.coupling_fit import learn_coupling
    from dmp_obstacle_avoidance.learning.neural_fit import learn_neural_coupling
    from dmp_obstacle_avoidance.learning.demonstrations import load_demo_set
    from dmp_obstacle_avoidance.coupling.features import FeatureBasis
    from dmp_obstacle_avoidance.coupling.neural import NeuralConfig
    from dmp_obstacle_avoidance.coupling.model_files import save_model
    values = _parameter_values(args.params)  # before learning: a bad file is refused at once
    demo_set = load_demo_set(args.demos).select_shapes(args.shapes)
    held = None
    if args.held_out_every > 0:  # the trials `dmp-oa evaluate` scores are kept out of training
        demo_set, held = demo_set.split(args.held_out_every)
        print(f"Holding out {len(held.trials)} obstacle trials (every {args.held_out_every}th) for evaluation")
    start = time.perf_counter()
    # the term is learnt on the obstacles as this controller shows them to it: grown by its inflation
    inflation = float(values["obstacle_inflation"])
    print(f"Obstacles grown by the controller's obstacle_inflation, {inflation:g} m, as its coupling term sees them")
    if args.model == "linear" and args.corrective_through != "dmp":
        raise CliError("--corrective-through controller is the neural model's (--model neural)")
    if args.model == "neural":
        if args.basis:
            raise CliError("--basis is the linear model's feature basis; the neural model has none")
        print(f"Learning (neural, hidden layers {args.hidden}, {args.corrective} corrective iterations "
              f"through the {args.corrective_through}) from {args.demos}:")
        executed = None
        if args.corrective_through == "controller":
            from dmp_obstacle_avoidance.learning.held_out import executed_states
            executed = executed_states(_controller_from(values)[1])
        dmp, model, report = learn_neural_coupling(demo_set, NeuralConfig(hidden=args.hidden),
                                                   corrective_iterations=args.corrective, progress=_progress,
                                                   executed=executed, obstacle_inflation=inflation)
        print(f"weighted curvature MSE {report['training_mse']:.3g} 1/m^2 on {report['samples']} samples")
    else:
        basis = FeatureBasis.from_config(args.basis) if args.basis else FeatureBasis.default()
        print(f"Learning ({args.method}, {args.structure}, {args.corrective} corrective iterations) "
              f"from {args.demos}:")
        dmp, model, reports, _ = learn_coupling(demo_set, basis, method=args.method, structure=args.structure,
                                                corrective_iterations=args.corrective, prior=args.prior,
                                                progress=_progress, obstacle_inflation=inflation)
        print(f"{'axis':<5} {'w_min':>10} {'w_max':>10} {'MSE':>9} {'active':>7}")
        for axis, r in zip("xyz", reports):
            print(f"{axis:<5} {r.w_min:>10.3g} {r.w_max:>10.3g} {r.mse:>9.3g} {r.active:>7d}")
    out = Path(args.out)
    candidate = out.with_name(out.name + ".candidate.npz")
    save_model(candidate, dmp, model, {"demos": str(args.demos), "shapes": args.shapes or "all",
                                       "held_out_every": args.held_out_every})
    try:
        shipped = _check_held_out(candidate, out.name, held.trials if held else [], values, args.allow_collisions)
    except BaseException:
        candidate.unlink(missing_ok=True)
        raise
    if not shipped:
        candidate.unlink(missing_ok=True)
        return 1
    candidate.replace(out)
    print(f"Wrote {out} in {time.perf_counter() - start:.1f} s")
    return 0


def _check_held_out(model_path: Path, name: str, trials, values: dict, allow_collisions: bool) -> bool:
    """Unroll the held-out trials through the controller (the barrier on) with the model at
    ``model_path``; False (and why) when one collides, unless ``allow_collisions``."""
    from dmp_obstacle_avoidance.learning.held_out import summarise, unroll_trials, with_barrier
    if not trials:
        print("No held-out trials: the model is not checked by unrolling (--held-out-every 0)")
        return True
    from dataclasses import replace
    choice, config = _controller_from(values, model_path)
    alone = summarise(unroll_trials(trials, choice.coupling, choice.dmp, replace(config, barrier=False)))
    print(f"Held-out trials, the learnt term alone (barrier off): {alone['collisions']} of {alone['trials']} "
          f"collide, minimum clearance {1000 * alone['min_clearance']:.1f} mm; NMSE per axis median "
          f"{_rounded(alone['nmse_median'])}")
    runs = unroll_trials(trials, choice.coupling, choice.dmp, with_barrier(config), progress=_progress)
    figures = summarise(runs)
    print(f"Held-out trials through the controller (barrier on, the executed path): {figures['collisions']} of "
          f"{len(runs)} collide, {figures['goal_misses']} miss the goal by 1 cm or more; NMSE per axis median "
          f"{_rounded(figures['nmse_median'])}, worst {_rounded(figures['nmse_max'])}")
    colliding = [r for r in runs if r.collides]
    for run in colliding:
        print(f"  collides: {run.trial.file} ({run.trial.obstacles[0].kind}), "
              f"clearance {1000 * run.min_clearance:.1f} mm", file=sys.stderr)
    if colliding and not allow_collisions:
        print(f"error: not writing {name}: {len(colliding)} held-out "
              "trials collide when unrolled through the controller (--allow-collisions writes it anyway)",
              file=sys.stderr)
        return False
    return True


def _rounded(values, digits: int = 3):
    return [round(float(v), digits) for v in values]


def _parameter_values(params, node: str = "dmp_controller") -> dict:
    """A node's parameter file's values (the shipped defaults without one); a refused file is a
    ``CliError`` with the reason."""
    from dmp_obstacle_avoidance.common.parameters import defaults
    from dmp_obstacle_avoidance.ros.parameter_tables import TABLES, load_parameter_file
    try:
        return load_parameter_file(params, node) if params else defaults(TABLES[node])
    except ValueError as exc:
        raise CliError(str(exc)) from None


def cmd_make_model(args) -> int:
    import time
    from dmp_obstacle_avoidance.learning.default_model import build_default_model
    start = time.perf_counter()
    print("Building the default coupling model:")
    path = build_default_model(args.out, args.demos, progress=_progress)
    print(f"Wrote {path} in {time.perf_counter() - start:.1f} s")
    return 0


def cmd_evaluate(args) -> int:
    from dmp_obstacle_avoidance.tools.evaluation import write_report
    report = write_report(args.model, args.demos, args.out, shapes=args.shapes, progress=_progress,
                          controller_values=_parameter_values(args.params))
    print(f"Wrote {report}")
    return 0


def _controller_from(values: dict, model=None):
    """The coupling choice and the ``ControllerConfig`` of a controller parameter set (``model``
    overrides its ``model_file``); the choice's warnings go to stderr."""
    from dmp_obstacle_avoidance.ros.parameter_tables import controller_setup
    _, choice, config = controller_setup(values, model)
    for warning in choice.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    return choice, config


def _scale_out(args) -> dict:
    """``map_in_order``'s ``jobs`` and ``ray_address`` from ``--jobs`` and ``--ray``."""
    if args.jobs < 1:
        raise CliError(f"--jobs must be at least 1, got {args.jobs}")
    return {"jobs": args.jobs, "ray_address": args.ray}


def cmd_rollout(args) -> int:
    """Each scene through ``ReactiveController.tick`` (control.rollout), as the node runs it."""
    from dmp_obstacle_avoidance.geometry.scenes import load_scene
    from dmp_obstacle_avoidance.learning.demonstrations import write_trial_csv
    from dmp_obstacle_avoidance.tools.scale_out import map_in_order
    from dmp_obstacle_avoidance.tools.scene_workers import describe_rollout, rollout_worker
    values = _parameter_values(args.params)
    choice, config = _controller_from(values, args.model)
    out = Path(args.out)
    if out.suffix == ".csv":
        raise CliError(f"--out is a directory (one <scene>.csv per scene), got the file name {out}")
    try:
        scenes = [load_scene(scene_file) for scene_file in args.scene]
    except (OSError, ValueError) as exc:
        raise CliError(str(exc)) from None
    print(f"Coupling: {choice.description}; {values['rate_hz']:g} Hz, barrier {'on' if config.barrier else 'off'}")
    for timed in map_in_order(rollout_worker, (values, args.model), scenes, **_scale_out(args)):
        target = out / f"{timed.scene.name}.csv"
        target.parent.mkdir(parents=True, exist_ok=True)
        write_trial_csv(target, timed.run.t, timed.run.y)
        print(f"{describe_rollout(timed)} -> {target}")
    return 0


def cmd_simulate(args) -> int:
    """Each scene through the controller and the arm simulator cores, closed in
    simulated time (closed_loop.simulation): the arm judged, not a point."""
    from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path
    from dmp_obstacle_avoidance.tools.scale_out import map_in_order
    from dmp_obstacle_avoidance.tools.scene_workers import describe_simulated, simulate_worker
    values = _parameter_values(args.params)
    sim_values = _parameter_values(args.sim_params, "iiwa_sim")
    try:
        scenes = [load_scene(scenario_path(name)) for name in args.scene]
    except (OSError, ValueError) as exc:
        raise CliError(str(exc)) from None
    choice, config = _controller_from(values, args.model)
    arm = "only the controlled point avoids" if args.no_arm_avoidance else (
        f"link rows {'on' if config.arm_rows else 'off'}, {len(config.tool_point_offsets)} tool points, "
        f"null-space link avoidance {'on' if sim_values['link_avoidance'] else 'off'}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"Coupling: {choice.description}; controller {values['rate_hz']:g} Hz, physics "
          f"{sim_values['physics_rate_hz']:g} Hz; barrier {'on' if config.barrier else 'off'}, {arm}")
    if args.busy_machine is not None:
        print(f"A busy machine's timing (seed {args.busy_machine}): {BUSY_SUMMARY}")
    worker_args = (values, sim_values, args.model, args.no_arm_avoidance, args.busy_machine)
    contacts, successes = {}, 0
    for timed in map_in_order(simulate_worker, worker_args, scenes, **_scale_out(args)):
        target = timed.run.write_csv(out / f"{timed.scene.name}.csv")
        print(f"{describe_simulated(timed)} -> {target}")
        successes += timed.run.success
        if timed.run.contact:
            contacts[timed.run.contact_link] = contacts.get(timed.run.contact_link, 0) + 1
    by_link = ", ".join(f"{link}: {n}" for link, n in sorted(contacts.items())) or "none"
    print(f"{successes} of {len(scenes)} scenes succeeded; scenes with a contact, by link: {by_link}")
    return 0


def cmd_import_bag(args) -> int:
    from dmp_obstacle_avoidance.tools.bag_import import import_bag
    trial = import_bag(args.bag, args.demos, args.hand_topic, args.obstacles_topic, args.subject, args.path,
                       args.direction)
    print(f"Imported {trial.file}: {len(trial.t)} samples over {trial.duration:.2f} s, {trial.kind}, "
          f"{len(trial.obstacles)} obstacles -> {args.demos}")
    return 0


def cmd_params(args) -> int:
    from dmp_obstacle_avoidance.common.parameters import markdown, yaml_text
    from dmp_obstacle_avoidance.ros.parameter_tables import TABLES
    if args.yaml and not args.node:
        print(f"dmp-oa params --yaml: name the node ({', '.join(TABLES)})", file=sys.stderr)
        return 2
    nodes = [args.node] if args.node else list(TABLES)
    if args.yaml:
        text = yaml_text(args.node, TABLES[args.node])
    else:
        text = "\n".join(markdown(node, TABLES[node]) for node in nodes)
        if args.markdown:
            text = PARAMETERS_HEADER + "\n" + text
    return _write_or_print(text, args.out)


def _write_or_print(text: str, out) -> int:
    if out:
        Path(out).write_text(text)
        print(f"Wrote {out}")
    else:
        print(text, end="")
    return 0


def cmd_ros_api(args) -> int:
    from dmp_obstacle_avoidance.ros.interfaces import markdown
    text = markdown()
    return _write_or_print(text, args.out)


PARAMETERS_HEADER = """# Node parameters

Generated from the tables in `dmp_obstacle_avoidance/control/config.py` (the controller's),
`dmp_obstacle_avoidance/bridge/config.py` (the arm bridge's) and
`dmp_obstacle_avoidance/ros/parameter_tables.py` (the others') by `dmp-oa params --markdown --out docs/parameters.md`;
the shipped `config/<node>.yaml` files are generated from them too (`dmp-oa params <node> --yaml`).
*live*: a change at run time (`ros2 param set`) takes effect on the next tick; *restart*: refused at run time
with that reason.

## Adding a parameter

One entry in the table, then its use. For a controller setting, the entry's `group="controller"`
makes it a field of `ControllerConfig` with its default and range check; the node declares it, and
a live one reaches the running controller:

```python
# dmp_obstacle_avoidance/control/config.py, in CONTROLLER
P("approach_speed", 0.2, "speed cap while the point is within 5 cm of the goal", "m/s", (0.01, 1.0),
  live=True, group="controller"),
```

`ControllerConfig().approach_speed` is then 0.2, `ControllerConfig(approach_speed=3.0).validate()`
refuses it with the range, and `ros2 param set /dmp_controller approach_speed 0.1` changes it on the
next tick. Regenerate the files the tests compare: `dmp-oa params --markdown --out docs/parameters.md`
and `dmp-oa params dmp_controller --yaml --out config/controller.yaml`. `group="coupling"` makes it a
field of `CouplingParameters` instead, and `group="node"` (the default) leaves it to the node.
"""


def _scale_out_arguments(parser):
    parser.add_argument("--jobs", type=int, default=1, help="scenes in this many local processes (same CSVs)")
    parser.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                        help="run the scenes on a Ray cluster (ADDRESS, e.g. auto; none: a local instance) "
                             "with --jobs actors; needs pip install .[ray]")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dmp-oa", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the nodes through an obstacle scenario, print the outcome, write "
                                        "report, plots and a rosbag2")
    demo.add_argument("--scenario", default="sphere_mid_motion", help="shipped scenario name or a YAML path")
    demo.add_argument("--all", action="store_true", help="every shipped scenario, one table")
    demo.add_argument("--coupling", choices=["learnt", "hand_tuned", "barrier", "none"], default="learnt",
                      help="learnt: the default model (learnt first when missing), with the collision barrier; "
                           "hand_tuned: eq. 5.1b with the barrier; barrier: the barrier alone; none: nothing "
                           "avoids")
    demo.add_argument("--bridge", action="store_true", help="four nodes: arm_bridge turns the setpoints into joint "
                                                             "commands and iiwa_sim takes them as a ros2_control arm")
    demo.add_argument("--camera", action="store_true", help="the scene reaches the controller through iiwa_sim's "
                                                             "simulated depth camera (points) alone, not as markers")
    demo.add_argument("--no-bag", action="store_true", help="do not write the rosbag2")
    demo.add_argument("--timeout", type=float, default=120.0, help="longest run per scenario (s)")
    demo.add_argument("--offline", action="store_true",
                      help="no ROS: a DMP from --demo unrolled past a sphere (hand-tuned and Pastor terms)")
    demo.add_argument("--demo", help="--offline: a t,x,y,z CSV demonstration (default: the bundled one)")
    demo.add_argument("--radius", type=float, default=0.06, help="--offline: sphere radius in metres")
    demo.add_argument("--out", default=None, help="output folder (default out/demo, offline: out/demo/offline)")
    demo.set_defaults(func=cmd_demo)

    gen = sub.add_parser("generate-demos", help="write a human-like demonstration set")
    gen.add_argument("--out", required=True)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--subjects", type=int, default=4)
    gen.add_argument("--shapes", nargs="+", choices=["sphere", "cylinder", "ellipsoid", "box"])
    gen.add_argument("--layout", choices=["workspace", "fig7_3"], default="workspace",
                     help="workspace: random scenes over the iiwa workspace (the default set); fig7_3: the "
                          "thesis' two paths with three obstacle positions")
    gen.add_argument("--scenes", type=int, default=60, help="workspace: random scenes per subject")
    gen.add_argument("--repetitions", type=int, default=2, help="fig7_3: repetitions per path and obstacle")
    gen.add_argument("--mixed-modes", action="store_true",
                     help="fig7_3: subjects differ in going over/around ellipsoids")
    gen.set_defaults(func=cmd_generate_demos)

    learn = sub.add_parser("learn", help="learn a coupling model from a demonstration set")
    learn.add_argument("demos")
    learn.add_argument("--out", required=True)
    learn.add_argument("--model", choices=["linear", "neural"], default="linear",
                       help="linear: the thesis' feature basis (ch. 5); neural: a network on obstacle features in a "
                            "local frame (Rai et al. 2017), trained with scikit-learn")
    learn.add_argument("--hidden", type=int, nargs="+", default=[64, 64], help="neural: hidden layer sizes")
    learn.add_argument("--corrective-through", choices=["dmp", "controller"], default="dmp",
                       help="neural: unroll the corrective iterations through the DMP alone, or through the "
                            "controller of --params as it executes (barrier, arm points, limits; slower)")
    learn.add_argument("--method", choices=["ridge", "ard", "ard_em", "bounded"], default="ridge",
                       help="ard: sequential evidence maximisation (Tipping & Faul 2003); ard_em: the EM "
                            "updates of eq. 5.12 (scikit-learn's); bounded: ARD selection + ridge refit")
    learn.add_argument("--structure", choices=["per_axis", "shared"], default="shared",
                       help="shared: one gamma per vector feature for all axes (eq. 5.1b's form, rotation-"
                            "equivariant; the default model's); per_axis: every axis on every component (thesis 5.2)")
    learn.add_argument("--corrective", type=int, default=3, help="corrective (DAgger) iterations")
    learn.add_argument("--basis", help="feature basis YAML")
    learn.add_argument("--prior", choices=["none", "hand_tuned"], default="none",
                       help="ridge shrinks towards this model (hand_tuned: eq. 5.1b, gamma 1000, 1000, 10)")
    learn.add_argument("--shapes", nargs="+", help="learn from trials with these obstacle shapes only")
    learn.add_argument("--held-out-every", type=int, default=5,
                       help="keep every n-th obstacle trial out of training (0: train on all)")
    learn.add_argument("--params", help="controller parameter YAML the held-out trials are unrolled with "
                                        "(default: the shipped defaults; the barrier is on)")
    learn.add_argument("--allow-collisions", action="store_true",
                       help="write the model even when held-out trials collide through the controller")
    learn.set_defaults(func=cmd_learn)

    make = sub.add_parser("make-model", help="rebuild the default model from the default generated demo set")
    make.add_argument("--out", help="model file (default: config/models/default_model.npz)")
    make.add_argument("--demos", help="demo set folder (generated when missing; default: data/demos/workspace)")
    make.set_defaults(func=cmd_make_model)

    ev = sub.add_parser("evaluate", help="report: Table 7.1 analogue, fits, unrolled trials")
    ev.add_argument("model")
    ev.add_argument("demos")
    ev.add_argument("--out", required=True)
    ev.add_argument("--shapes", nargs="+")
    ev.add_argument("--params", help="controller parameter YAML the held-out trials are unrolled with "
                                     "(default: the shipped defaults)")
    ev.set_defaults(func=cmd_evaluate)

    bag = sub.add_parser("import-bag", help="append a rosbag2 recording (sqlite3 or MCAP) to a demonstration set")
    bag.add_argument("bag")
    bag.add_argument("--demos", required=True)
    bag.add_argument("--hand-topic", default="/hand")
    bag.add_argument("--obstacles-topic", default="/obstacles")
    bag.add_argument("--subject", default="")
    bag.add_argument("--path", type=int, default=0)
    bag.add_argument("--direction", default="forward", choices=["forward", "backward"])
    bag.set_defaults(func=cmd_import_bag)

    params = sub.add_parser("params", help="print the nodes' parameter tables (name, type, default, range, "
                                           "unit, live or restart-only)")
    params.add_argument("node", nargs="?", choices=["dmp_controller", "iiwa_sim", "obstacle_scenario", "arm_bridge"])
    params.add_argument("--markdown", action="store_true", help="with the docs header")
    params.add_argument("--yaml", action="store_true", help="the node's ROS parameter file with every default "
                        "(config/<node>.yaml is this)")
    params.add_argument("--out", help="write to this file")
    params.set_defaults(func=cmd_params)

    api = sub.add_parser("ros-api", help="every node's topics (type, QoS), services and parameters as Markdown "
                                         "(docs/ros_api.md is this)")
    api.add_argument("--out", help="write to this file")
    api.set_defaults(func=cmd_ros_api)

    roll = sub.add_parser("rollout", help="unroll scenes through the controller's tick (as the node runs it, "
                                          "perfect tracker) -> DIR/<scene name>.csv with t,x,y,z per tick")
    roll.add_argument("model", nargs="?", help="a model file (default: the controller's, from --params)")
    roll.add_argument("--scene", required=True, nargs="+", help="scene YAML files")
    roll.add_argument("--params", help="controller parameter YAML (default: the shipped defaults)")
    roll.add_argument("--out", required=True, help="output directory (or one .csv for one scene)")
    _scale_out_arguments(roll)
    roll.set_defaults(func=cmd_rollout)

    simulate = sub.add_parser("simulate", help="run scenes through the controller and the arm simulator closed "
                                               "in simulated time (no ROS, faster than real time) -> "
                                               "DIR/<scene name>.csv with t,x,y,z,q1..q7,clearance,contacts per ms")
    simulate.add_argument("model", nargs="?", help="a model file (default: the controller's, from --params)")
    simulate.add_argument("--scene", required=True, nargs="+", help="scene / scenario YAML files (or shipped names)")
    simulate.add_argument("--params", help="controller parameter YAML (default: the shipped defaults)")
    simulate.add_argument("--sim-params", help="iiwa_sim parameter YAML (default: the shipped defaults)")
    simulate.add_argument("--no-arm-avoidance", action="store_true",
                          help="no link rows, no tool points and no null-space link avoidance: only the controlled point "
                               "avoids")
    simulate.add_argument("--busy-machine", type=int, metavar="SEED",
                          help="replay a busy machine's timing, seeded (closed_loop.busy_machine): " + BUSY_SUMMARY)
    simulate.add_argument("--out", required=True, help="output directory")
    _scale_out_arguments(simulate)
    simulate.set_defaults(func=cmd_simulate)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # The user's mistakes (a bad file, a too small set) are reported without a traceback; any
    # other exception is a bug and keeps its traceback.
    from dmp_obstacle_avoidance.coupling.model_format import ModelFileError
    from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError
    try:
        return int(args.func(args) or 0)
    except (CliError, DemonstrationError, ModelFileError) as exc:
        print(f"dmp-oa {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
