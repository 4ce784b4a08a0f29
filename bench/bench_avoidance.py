"""Avoidance quality over seeded random scenes (JSON lines), through the node's tick.

Scenes: ``control.random_scenes`` (4 posed shapes -- sphere radius 3-8 cm,
ellipsoid semi-axes 3-9 cm, cylinder radius 2-5 cm and height 10-30 cm, box
edges 4-14 cm; starts and goals 0.3-0.7 m apart in x 0.35-0.65, y -0.4-0.4,
z 0.25-0.65; durations 1-2.5 s; appearing up to 35 % into the movement, 20 %
moving up to 0.1 m/s; every nominal path hits its obstacle). Success is
counted over the *fair* scenes (the nominal path at least 3 cm from the
obstacle when it appears); the others are reported apart.

Every run is ``control.rollout.rollout_scene`` -- ``ReactiveController.tick`` at
1 kHz with a perfect tracker, the shipped ``ControllerConfig`` (limits,
inflation, coupling safety, barrier) -- so the figures are the node's.
Configurations: the shipped default controller (learnt model, barrier on,
the links' rows of the arm the IK puts along the path); the same with the controlled point only; the learnt model alone and the hand-tuned eq. 5.1b
alone (barrier off; clamped at ``ALONE_COUPLING_MAX``, not the shipped ``coupling_max``); the barrier alone (no coupling); the Pastor steering term
at gamma 1,000 and 10,000 (barrier off).

Per configuration and per shape: success (no contact of the controlled point
with the obstacle and goal error < 1 cm), contacts, goal misses, minimum
clearance, median / p90 path overhead (path length over the nominal path's),
median / p90 peak acceleration, NaN runs; ``avoidance_goal_free`` repeats the
figures over the fair scenes whose goal the inflated tool can reach (the
obstacle never within inflation + margin of it), ``avoidance_arm_goal_free``
over those whose goal the shipped controller's whole model of the arm can
reach (``arm_model_clearance_at_goal``: with the setpoint at the goal and the
arm the IK puts there, every link's capsule is clear of the obstacle, else the
barrier stops short by design). ``overhead_lower_bound`` is, per
scene, the shortest path around the obstacle's inscribed sphere grown by the
tool's inflation and the barrier margin (static, at its appearance pose):
no avoidance that keeps the inflated tool clear can do better.
``tool_overhead_bound`` is tighter: the nominal path up to
the obstacle's appearance, then the shortest way from there to the goal
around every ball inside the obstacle grown exactly (``Obstacle.rounded``;
``shortest_path_bound``),
turning on the spot; over the fair scenes where neither the point at the
appearance nor the goal is already within the tool's clearance (those are
counted: no path keeps the tool clear there; ``..._blocked_at_0`` puts them
at 0 %, ``..._static`` leaves out the moving obstacles, which the bound takes
at their appearance pose, so only for static ones is it rigorous).
``point_overhead_bound`` is the same for the bare point (the barrier margin
only): what a judge of the point alone would allow if the tool did not have
to stay clear. ``tool_acceleration_bound`` (``acceleration_lower_bound``) is the
least peak acceleration that can keep the tool clear from the nominal state at
the appearance: its p90, and the share of fair scenes where it exceeds 5 m/s^2.

What the point's judge does not see: ``avoidance_arm_ceiling`` asks the real
arm (PyBullet's link shapes, the shipped simulator's IK) whether it can hold
each fair scene's goal at all with the tool pointing down
(``arm_clearance_at_goal_any_posture``: its own posture, then sampled elbow
swivels and tool yaws). Where every posture has a link more than the goal
tolerance inside the obstacle throughout the settling window, or where the obstacle
appears with a link of the modelled arm inside it (``obstacle_appears_on_the_arm``, PyBullet's
link shapes in the shipped controller's arm posture at that time, which every configuration
shares), or where the goal is out of the elbow's reach (``goal_out_of_reach``, as ``--sim``
judges it: the wrist nearer the shoulder than the elbow's URDF limit allows, by more than the
goal tolerance), no controller that keeps the arm clear can succeed: ``success_upper_bound_arm_clear``
is the share of the others, and ``avoidance_arm_feasible`` repeats the figures over them. Some of those
postures are on another branch of the arm's inverse kinematics (elbow, shoulder or wrist
flipped), which a null-space motion cannot reach: ``avoidance_arm_feasible_on_branch``
repeats the figures over the scenes where a posture of the IK's own self-motion at the goal
(``arm_clearance_along_self_motion``) is within the same tolerance. ``avoidance_arm_clear_at_goal``
reads "arm-feasible" to the letter: the arm stands *at* the goal (in reach with no tolerance) with no
link inside the obstacle in some posture, and the obstacle does not appear on it; the arm-feasible
scenes it leaves out are those a run can only succeed on by stopping up to the 1 cm tolerance short.

Run: ``.venv/bin/python bench/bench_avoidance.py [--scenes 500] [--seed 1] [--jobs 2]``
(the controller defaults were tuned on ``random_scenes.TUNING_SEED`` only).

``--sim`` judges the *arm* instead: every scene runs through
``closed_loop.simulation`` (the ``ReactiveController`` and the ``ArmSimulator``
cores closed at 1 kHz, PyBullet physics, the shipped YAMLs' defaults), and
success is no contact of any link with the obstacle and the end effector within
1 cm of the goal. Configurations: the shipped defaults (the links' rows in the
controller from the measured joint states, link avoidance in the IK's null
space), whole-arm avoidance off (the controlled point alone avoids) and the
IK's link avoidance alone off (the controller's link rows still on), and the
barrier alone (the shipped loop with no coupling term), to tell what each part
buys. Figures as offline plus the minimum arm clearance, the
link that came closest (per failure), the contacts per link, the runs that end
with a link in contact (``ended_in_contact``) and the longest time any run spent
in contact (``longest_contact_s``), the peak
acceleration of the measured end effector (``SimulatedRun.peak_measured_acceleration``)
beside the setpoint's, and the speed (simulated over wall time). ``arm_fair`` repeats them over the scenes where the arm itself
was at least 3 cm from the obstacle when it appeared (an obstacle that appears
on the forearm leaves nothing to avoid); ``arm_goal_free`` over those whose
goal the arm can hold clear (its clearance at rest at the goal, flange down,
with the obstacle at its last pose, at least 1 cm). ``success_upper_bound`` is what no controller
can beat on these scenes: a fair scene is infeasible when the obstacle appears on the arm (every
configuration moves alike until then, so the contact is nobody's doing), when the flange, which
the end-effector pose fixes, penetrates it by more than the goal tolerance at the goal throughout the
settling window, or when the goal is out of the flange-down arm's reach (``wrist_reach``: the wrist
nearer the shoulder than the elbow's limit allows); ``avoidance_sim_feasible`` repeats the figures
over the others. ``avoidance_sim_arm_feasible`` repeats them over the *arm-feasible* scenes: the
obstacle does not appear on the arm, the goal is in reach, and some posture of the real arm holds
the goal with the tool down and no link more than the goal tolerance inside the obstacle
(``arm_clearance_at_goal_any_posture``, as ``avoidance_arm_ceiling`` offline);
``avoidance_sim_arm_clear_at_goal`` over those where it stands at the goal with no link inside
(as ``avoidance_arm_clear_at_goal`` offline).
"""
import argparse
import multiprocessing
import time
from typing import NamedTuple, Optional

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.closed_loop.bounds import PointBounds, arm_model_clearance_at_goal, point_bounds

from dmp_obstacle_avoidance.control.config import POINT_ONLY
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
from dmp_obstacle_avoidance.control.random_scenes import SHAPES, TUNING_SEED, clearance_along, random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel, steering_term
from dmp_obstacle_avoidance.coupling.model_files import default_model_path, load_model_file
from dmp_obstacle_avoidance.sim.goal_feasibility import (arm_clearance_along_self_motion, arm_clearance_at_appearance,
                                                          arm_clearance_at_goal, arm_clearance_at_goal_any_posture,
                                                         flange_blocked_at_goal, goal_out_of_reach, wrist_reach)

CONFIGS = ("shipped default controller", "shipped, controlled point only", "learnt alone", "hand-tuned alone",
           "barrier alone", "Pastor gamma 1000", "Pastor gamma 10000")


class SceneResult(NamedTuple):
    """One scene's figures: per configuration a row of outcomes, and (offline) its bounds."""

    index: int
    shape: str
    fair: bool
    bounds: Optional[PointBounds]
    rows: dict
    arm_run: Optional[tuple] = None  # (t, q) of the first configuration that models the arm


class Pastor:
    """The steering term alone, at the obstacle centre (eq. 4.1f)."""

    def __init__(self, gamma):
        self.gamma = gamma

    def __call__(self, t, y, yd, obstacles, goal=None, tau=1.0):
        c = np.zeros(3)
        for ob in obstacles:
            c += steering_term(y, yd, ob.center, gamma=self.gamma)
        return c


#: the terms alone (barrier off) are judged with the clamp at 100 m/s^2, as the thesis' terms act, not the
#: shipped ``coupling_max``, which is chosen for a term beside the barrier (docs/avoidance.md)
ALONE_COUPLING_MAX = 100.0


def configurations():
    choice = build_coupling()
    alone = CouplingParameters(coupling_max=ALONE_COUPLING_MAX)
    _, learnt = load_model_file(default_model_path(), alone.safety())
    off = ControllerConfig(barrier=False)
    return choice.dmp, {
        "shipped default controller": (choice.coupling, ControllerConfig()),
        "shipped, controlled point only": (choice.coupling, ControllerConfig(**POINT_ONLY)),
        "learnt alone": (learnt, off),
        "hand-tuned alone": (alone.hand_tuned(), off),
        "barrier alone": (CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0)), ControllerConfig()),
        "Pastor gamma 1000": (Pastor(1000.0), ControllerConfig(barrier=False, backend="numpy")),
        "Pastor gamma 10000": (Pastor(10000.0), ControllerConfig(barrier=False, backend="numpy")),
    }


_STATE = {}


def _init():
    _STATE["dmp"], _STATE["configs"] = configurations()


def run_scene(item):
    rs_index, rs = item
    dmp, configs = _STATE["dmp"], _STATE["configs"]
    timed = rs.scene.obstacles[0]
    nominal_length = float(np.linalg.norm(np.diff(rs.nominal_y, axis=0), axis=1).sum())
    margin = ControllerConfig().barrier_margin
    inflation = ControllerConfig().obstacle_inflation + margin
    rows = {}
    arm_run = None
    for name, (coupling, config) in configs.items():
        run = rollout_scene(rs.scene, coupling, dmp, config)
        if arm_run is None and run.q is not None:
            arm_run = (run.t, run.q)
        finite = bool(np.all(np.isfinite(run.y)))
        clearance = float(clearance_along(timed, run.t, run.y).min()) if finite else -np.inf
        goal_error = float(np.linalg.norm(run.y[-1] - rs.scene.goal)) if finite else np.inf
        length = float(np.linalg.norm(np.diff(run.y, axis=0), axis=1).sum()) if finite else np.inf
        rows[name] = {"success": clearance > 0 and goal_error < 0.01, "contact": clearance <= 0,
                      "miss": goal_error >= 0.01, "clearance": clearance, "nan": not finite,
                      "overhead": length / nominal_length - 1.0,
                      "peak_acc": float(np.linalg.norm(run.ydd, axis=1).max()) if finite else np.inf,
                      "barrier_ticks": int(run.limit_counts.get("barrier", 0))}
    bounds = point_bounds(rs, inflation, margin)
    # can the inflated tool be at the goal at all? (an obstacle 3-4.5 cm from it: the barrier stops short)
    later = np.linspace(timed.appear, 2.0 * rs.scene.duration + 1.0, 80)
    goal_free = float(clearance_along(timed, later, np.repeat(rs.scene.goal[None], len(later), 0)).min()) >= inflation
    arm_goal_free = goal_free and arm_model_clearance_at_goal(rs.scene, later, dmp=dmp) >= 0.0
    for row in rows.values():
        row["goal_free"], row["arm_goal_free"] = goal_free, arm_goal_free
    return SceneResult(rs_index, rs.shape, rs.fair, bounds, rows, arm_run)


SIM_CONFIGS = ("shipped defaults (whole arm)", "whole-arm avoidance off", "null-space link avoidance off (link rows on)",
               "barrier alone (no coupling term, whole arm)")
#: ``--busy-machine SEED``: the shipped defaults again with a busy machine's timing (closed_loop.busy_machine)
BUSY_CONFIG = "shipped defaults, a busy machine's timing"


def _init_sim(busy_machine=None):
    from dmp_obstacle_avoidance.closed_loop.busy_machine import timing
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    from dmp_obstacle_avoidance.common.parameters import defaults
    from dmp_obstacle_avoidance.ros.parameter_tables import IIWA_SIM, sim_config
    choice = build_coupling()
    on = defaults(IIWA_SIM)
    off = dict(on, link_avoidance=False)
    point = ControllerConfig(**POINT_ONLY)
    _STATE["dmp"] = choice.dmp
    # (loop, controller config, coupling term); a loop of its own each: the feasibility tests place the
    # shipped one's arm from where its last run left it
    _STATE["sim"] = {SIM_CONFIGS[0]: (ClosedLoop(sim_config(on)), ControllerConfig(), choice.coupling),
                     SIM_CONFIGS[1]: (ClosedLoop(sim_config(off)), point, choice.coupling),
                     SIM_CONFIGS[2]: (ClosedLoop(sim_config(off)), ControllerConfig(), choice.coupling),
                     SIM_CONFIGS[3]: (ClosedLoop(sim_config(on)), ControllerConfig(),
                                      CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0)))}
    _STATE["timing"] = {}
    if busy_machine is not None:
        _STATE["sim"][BUSY_CONFIG] = (ClosedLoop(sim_config(on)), ControllerConfig(), choice.coupling)
        _STATE["timing"][BUSY_CONFIG] = timing(busy_machine)
    _STATE["reach"] = wrist_reach(_STATE["sim"][SIM_CONFIGS[0]][0].simulator)


def _init_arm():
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    from dmp_obstacle_avoidance.common.parameters import defaults
    from dmp_obstacle_avoidance.ros.parameter_tables import IIWA_SIM, sim_config
    _STATE["arm"] = ClosedLoop(sim_config(defaults(IIWA_SIM)), judge_process=False)
    _STATE["reach"] = wrist_reach(_STATE["arm"].simulator)


def arm_clear_at_goal(at_goal, on_arm: bool, beyond_reach: bool) -> bool:
    """The stricter reading of arm-feasible: the arm stands *at* the goal (in the flange-down reach
    with no tolerance), tool down, with no link inside the obstacle (some posture's clearance is not
    negative), and the obstacle does not appear on it. ``arm_feasible`` allows the goal tolerance
    (1 cm) both in the reach and inside the obstacle: a run may stop that far short."""
    return at_goal.best >= 0.0 and not (on_arm or beyond_reach)


def run_arm_at_goal(item):
    """The real arm's clearance at the goal (any posture; along the IK's own self-motion), in the
    modelled arm's posture when the obstacle appears (``arm_run``, a run's ``(t, q)``) its links'
    clearance then, and whether the goal is out of the elbow's reach (as ``--sim`` judges it)."""
    rs_index, rs, arm_run = item
    sim = _STATE["arm"].simulator
    at_appearance = np.inf if arm_run is None else arm_clearance_at_appearance(sim, rs.scene, *arm_run)
    # sampled until a posture is clear, not only within the goal tolerance: both verdicts come from it
    return rs_index, (arm_clearance_at_goal_any_posture(sim, rs.scene, tolerance=0.0, seed=rs_index),
                      arm_clearance_along_self_motion(sim, rs.scene), at_appearance,
                      goal_out_of_reach(rs.scene, _STATE["reach"]),
                      goal_out_of_reach(rs.scene, _STATE["reach"], tolerance=0.0))


def run_scene_sim(item):
    rs_index, rs = item
    timed = rs.scene.obstacles[0]
    nominal_length = float(np.linalg.norm(np.diff(rs.nominal_y, axis=0), axis=1).sum())
    rows = {}
    for name, (loop, config, coupling) in _STATE["sim"].items():
        started = time.perf_counter()
        run = loop.run(rs.scene, coupling, _STATE["dmp"], config, **_STATE["timing"].get(name, {}))
        wall = time.perf_counter() - started
        finite = bool(np.all(np.isfinite(run.y)))
        appear = min(int(np.searchsorted(run.t, timed.appear)), len(run.t) - 1)
        length = float(np.linalg.norm(np.diff(run.y, axis=0), axis=1).sum()) if finite else np.inf
        rows[name] = {"success": run.success, "contact": run.contact, "miss": run.goal_error >= 0.01,
                      "clearance": run.min_clearance, "nan": not finite, "overhead": length / nominal_length - 1.0,
                      "peak_acc": float(np.linalg.norm(run.setpoint_acceleration, axis=1).max()),
                      "peak_measured_acc": run.peak_measured_acceleration,
                      "closest_link": run.closest_link, "contact_link": run.contact_link,
                      "limits_kept": run.joint_limits_kept,
                      "arm_clearance_at_appearance": float(run.clearance[appear]),
                      "ended_in_contact": bool(run.clearance[-1] <= 0.0),
                      "contact_seconds": float(np.sum(run.clearance <= 0.0) * np.median(np.diff(run.t))),
                      "speed": float(run.t[-1] / wall)}
    shipped = _STATE["sim"][SIM_CONFIGS[0]][0].simulator
    goal_clearance = arm_clearance_at_goal(shipped, rs.scene)
    # the arm can stand at the goal, tool down, with no link inside the obstacle (any yaw, any swivel)
    # (sampled until a posture is clear, not only within the goal tolerance: both verdicts come from it)
    at_goal = arm_clearance_at_goal_any_posture(shipped, rs.scene, tolerance=0.0, seed=rs_index)
    arm_feasible = at_goal.best >= -0.01
    flange_blocked = flange_blocked_at_goal(shipped, rs.scene)
    out_of_reach = goal_out_of_reach(rs.scene, _STATE["reach"])
    beyond_reach = goal_out_of_reach(rs.scene, _STATE["reach"], tolerance=0.0)
    # before the obstacle appears every configuration moves alike: touching then is nobody's doing
    contact_at_appearance = rows[SIM_CONFIGS[1]]["arm_clearance_at_appearance"] <= 0.0
    for row in rows.values():
        row["arm_fair"] = rows[SIM_CONFIGS[1]]["arm_clearance_at_appearance"] >= 0.03
        row["arm_goal_free"] = goal_clearance >= 0.01
        row["contact_at_appearance"], row["flange_blocked_at_goal"] = contact_at_appearance, flange_blocked
        row["goal_out_of_reach"] = out_of_reach
        row["feasible"] = not (contact_at_appearance or flange_blocked or out_of_reach)
        row["arm_feasible"] = arm_feasible and not (contact_at_appearance or out_of_reach)
        row["arm_clear_at_goal"] = arm_clear_at_goal(at_goal, contact_at_appearance, beyond_reach)
    return SceneResult(rs_index, rs.shape, rs.fair, None, rows)


def summary_sim(rows):
    out = summary(rows)
    if not rows:
        return out
    failures, contacts = {}, {}
    for r in rows:
        if not r["success"]:
            failures[r["closest_link"] or "none"] = failures.get(r["closest_link"] or "none", 0) + 1
        if r["contact_link"]:
            contacts[r["contact_link"]] = contacts.get(r["contact_link"], 0) + 1
    measured = np.array([r["peak_measured_acc"] for r in rows])
    out.update(min_arm_clearance_mm=out.pop("min_clearance_mm"), closest_link_of_failures=failures,
               contacts_by_link=contacts,
               peak_measured_acc_median=round(float(np.median(measured)), 2),
               peak_measured_acc_p90=round(float(np.percentile(measured, 90)), 2),
               ended_in_contact=sum(r["ended_in_contact"] for r in rows),
               longest_contact_s=round(max(r["contact_seconds"] for r in rows), 3),
               joint_limits_exceeded=sum(not r["limits_kept"] for r in rows),
               joint_limits_exceeded_without_contact=sum(not r["limits_kept"] and not r["contact"] for r in rows),
               speed_x_real_time_median=round(float(np.median([r["speed"] for r in rows])), 1))
    return out


def main_sim(args, scenes, started):
    with multiprocessing.Pool(args.jobs, initializer=_init_sim, initargs=(args.busy_machine,)) as pool:
        results = sorted(pool.imap_unordered(run_scene_sim, list(enumerate(scenes)), chunksize=2))
    fair = [r for r in results if r.fair]
    emit("avoidance_sim_scenes", seed=args.seed, scenes=len(results), fair=len(fair),
         unfair=len(results) - len(fair), arm_fair=sum(r.rows[SIM_CONFIGS[0]]["arm_fair"] for r in fair),
         arm_goal_free=sum(r.rows[SIM_CONFIGS[0]]["arm_goal_free"] for r in fair),
         infeasible_contact_at_appearance=sum(r.rows[SIM_CONFIGS[0]]["contact_at_appearance"] for r in fair),
         infeasible_flange_blocked_at_goal=sum(r.rows[SIM_CONFIGS[0]]["flange_blocked_at_goal"] for r in fair),
         infeasible_goal_out_of_reach=sum(r.rows[SIM_CONFIGS[0]]["goal_out_of_reach"] for r in fair),
         infeasible=sum(not r.rows[SIM_CONFIGS[0]]["feasible"] for r in fair),
         arm_feasible=sum(r.rows[SIM_CONFIGS[0]]["arm_feasible"] for r in fair),
         arm_clear_at_goal=sum(r.rows[SIM_CONFIGS[0]]["arm_clear_at_goal"] for r in fair),
         success_upper_bound=round(sum(r.rows[SIM_CONFIGS[0]]["feasible"] for r in fair) / max(len(fair), 1), 4),
         moving=sum(bool(np.any(s.scene.obstacles[0].obstacle.velocity)) for s in scenes),
         seconds=round(time.monotonic() - started, 1))
    for name in SIM_CONFIGS + ((BUSY_CONFIG,) if args.busy_machine is not None else ()):
        emit("avoidance_sim", configuration=name, seed=args.seed, **summary_sim([r.rows[name] for r in fair]))
        emit("avoidance_sim_arm_fair", configuration=name, seed=args.seed,
             **summary_sim([r.rows[name] for r in fair if r.rows[name]["arm_fair"]]))
        emit("avoidance_sim_feasible", configuration=name, seed=args.seed,
             **summary_sim([r.rows[name] for r in fair if r.rows[name]["feasible"]]))
        emit("avoidance_sim_arm_feasible", configuration=name, seed=args.seed,
             **summary_sim([r.rows[name] for r in fair if r.rows[name]["arm_feasible"]]))
        emit("avoidance_sim_arm_clear_at_goal", configuration=name, seed=args.seed,
             **summary_sim([r.rows[name] for r in fair if r.rows[name]["arm_clear_at_goal"]]))
        emit("avoidance_sim_arm_goal_free", configuration=name, seed=args.seed,
             **summary_sim([r.rows[name] for r in fair if r.rows[name]["arm_fair"] and r.rows[name]["arm_goal_free"]]))
        for kind in SHAPES:
            emit("avoidance_sim_by_shape", configuration=name, shape=kind,
                 **summary_sim([r.rows[name] for r in fair if r.shape == kind]))
        emit("avoidance_sim_unfair", configuration=name, **summary_sim([r.rows[name] for r in results if not r.fair]))


def summary(rows):
    if not rows:
        return {"scenes": 0}
    ov = np.array([r["overhead"] for r in rows])
    pk = np.array([r["peak_acc"] for r in rows])
    return {"scenes": len(rows), "success_rate": round(sum(r["success"] for r in rows) / len(rows), 4),
            "contacts": sum(r["contact"] for r in rows), "goal_misses": sum(r["miss"] for r in rows),
            "nan_runs": sum(r["nan"] for r in rows),
            "min_clearance_mm": round(1000 * min(r["clearance"] for r in rows), 1),
            "overhead_pct_median": round(100 * float(np.median(ov)), 2),
            "overhead_pct_p90": round(100 * float(np.percentile(ov, 90)), 2),
            "peak_acc_median": round(float(np.median(pk)), 2), "peak_acc_p90": round(float(np.percentile(pk, 90)), 2)}


def judged_scenes(count: int, seed: int, dmp, allow_tuning_seed: bool = False):
    """``random_scenes`` of ``seed`` with their nominal paths (no coupling, no barrier), refusing the
    seed the defaults were tuned on unless ``allow_tuning_seed``."""
    if seed == TUNING_SEED and not allow_tuning_seed:
        raise SystemExit(f"seed {TUNING_SEED} is the one the defaults were tuned on: judge on another")
    zero, nominal_config = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0)), ControllerConfig(barrier=False)

    def nominal(scene):
        run = rollout_scene(scene, zero, dmp, nominal_config, settle=0.0)
        return run.t, run.y
    return random_scenes(count, seed, nominal)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2, help="local processes (the scenes are independent: same figures)")
    parser.add_argument("--sim", action="store_true", help="judge the arm through the closed loop with physics")
    parser.add_argument("--allow-tuning-seed", action="store_true", help="(for tuning only: figures not to report)")
    parser.add_argument("--busy-machine", type=int, metavar="SEED",
                        help="--sim: one more row, the shipped defaults with a busy machine's timing "
                             "(dmp-oa simulate --busy-machine)")
    args = parser.parse_args()
    if not default_model_path().is_file():
        raise SystemExit(f"no default model at {default_model_path()}: run `make model`")
    started = time.monotonic()
    dmp, _ = configurations()
    scenes = judged_scenes(args.scenes, args.seed, dmp, allow_tuning_seed=args.allow_tuning_seed)
    if args.sim:
        return main_sim(args, scenes, started)
    with multiprocessing.Pool(args.jobs, initializer=_init) as pool:
        results = sorted(pool.imap_unordered(run_scene, list(enumerate(scenes)), chunksize=4))
    fair = [r for r in results if r.fair]
    bounds = np.array([r.bounds.inscribed for r in fair if np.isfinite(r.bounds.inscribed)])
    tool = np.array([r.bounds.tool for r in fair if r.bounds.tool is not None])
    point = np.array([r.bounds.point for r in fair if r.bounds.point is not None])
    # the blocked scenes at 0 %: the least the median over every fair scene can be
    tool_all = np.concatenate([tool, np.zeros(len(fair) - len(tool))])
    tool_static = np.array([r.bounds.tool for r in fair if r.bounds.tool is not None
                            and not np.any(scenes[r.index].scene.obstacles[0].obstacle.velocity)])
    emit("avoidance_scenes", seed=args.seed, scenes=len(results), fair=len(fair), unfair=len(results) - len(fair),
         moving=sum(bool(np.any(s.scene.obstacles[0].obstacle.velocity)) for s in scenes),
         overhead_lower_bound_pct_median=round(100 * float(np.median(bounds)), 2),
         overhead_lower_bound_pct_p90=round(100 * float(np.percentile(bounds, 90)), 2),
         tool_bound_scenes=len(tool), tool_blocked_at_appearance_or_goal=len(fair) - len(tool),
         tool_overhead_bound_pct_median=round(100 * float(np.median(tool)), 2),
         tool_overhead_bound_pct_p90=round(100 * float(np.percentile(tool, 90)), 2),
         tool_overhead_bound_blocked_at_0_pct_median=round(100 * float(np.median(tool_all)), 2),
         tool_overhead_bound_blocked_at_0_pct_p90=round(100 * float(np.percentile(tool_all, 90)), 2),
         tool_overhead_bound_static_pct_median=round(100 * float(np.median(tool_static)), 2),
         tool_overhead_bound_static_pct_p90=round(100 * float(np.percentile(tool_static, 90)), 2),
         point_overhead_bound_pct_median=round(100 * float(np.median(point)), 2),
         point_overhead_bound_pct_p90=round(100 * float(np.percentile(point, 90)), 2),
         tool_acceleration_bound_p90=round(float(np.percentile([r.bounds.tool_acceleration for r in fair], 90)), 2),
         tool_acceleration_bound_above_5_share=round(float(np.mean([r.bounds.tool_acceleration > 5.0
                                                                     for r in fair])), 4),
         seconds=round(time.monotonic() - started, 1))
    # what the point's judge does not see: can the real arm hold that goal at all?
    with multiprocessing.Pool(args.jobs, initializer=_init_arm) as pool:
        items = [(r.index, scenes[r.index], r.arm_run) for r in fair]
        at_goal = dict(pool.imap_unordered(run_arm_at_goal, items, chunksize=4))
    arm = {index: any_posture for index, (any_posture, *_) in at_goal.items()}
    # an obstacle that appears on the arm is touched by every controller (as --sim's contact_at_appearance),
    # and a goal out of the elbow's reach is reached by none
    on_arm = {index: appearing <= 0.0 for index, (_, _, appearing, *_) in at_goal.items()}
    out_of_reach = {index: out for index, (_, _, _, out, _) in at_goal.items()}
    feasible_at = {index: arm[index].best >= -0.01 and not (on_arm[index] or out_of_reach[index]) for index in arm}
    on_branch = {index: along >= -0.01 and not (on_arm[index] or out_of_reach[index])
                 for index, (_, along, *_) in at_goal.items()}
    clear_at = {index: arm_clear_at_goal(arm[index], on_arm[index], beyond)
                for index, (*_, beyond) in at_goal.items()}
    for r in fair:
        for row in r.rows.values():
            row["arm_feasible"] = feasible_at[r.index]
            row["arm_feasible_on_branch"] = on_branch[r.index]
            row["arm_clear_at_goal"] = clear_at[r.index]
    feasible = sum(feasible_at[r.index] for r in fair)
    emit("avoidance_arm_ceiling", seed=args.seed, fair=len(fair),
         arm_inside_at_goal_own_posture=sum(arm[r.index].own < 0.0 for r in fair),
         arm_blocked_at_goal_own_posture=sum(arm[r.index].own < -0.01 for r in fair),
         arm_blocked_at_goal_any_posture=sum(arm[r.index].best < -0.01 for r in fair),
         obstacle_appears_on_the_arm=sum(on_arm[r.index] for r in fair),
         goal_out_of_reach=sum(out_of_reach[r.index] for r in fair),
         arm_infeasible=len(fair) - feasible,
         arm_blocked_at_goal_along_the_self_motion=sum(not on_branch[r.index] for r in fair),
         arm_clear_at_goal=sum(clear_at[r.index] for r in fair),
         success_upper_bound_arm_clear=round(feasible / max(len(fair), 1), 4),
         seconds=round(time.monotonic() - started, 1))
    for name in CONFIGS:
        emit("avoidance", configuration=name, seed=args.seed, **summary([r.rows[name] for r in fair]))
        emit("avoidance_arm_feasible", configuration=name, seed=args.seed,
             **summary([r.rows[name] for r in fair if r.rows[name]["arm_feasible"]]))
        emit("avoidance_arm_feasible_on_branch", configuration=name, seed=args.seed,
             **summary([r.rows[name] for r in fair if r.rows[name]["arm_feasible_on_branch"]]))
        emit("avoidance_arm_clear_at_goal", configuration=name, seed=args.seed,
             **summary([r.rows[name] for r in fair if r.rows[name]["arm_clear_at_goal"]]))
        emit("avoidance_goal_free", configuration=name, seed=args.seed,
             **summary([r.rows[name] for r in fair if r.rows[name]["goal_free"]]))
        emit("avoidance_arm_goal_free", configuration=name, seed=args.seed,
             **summary([r.rows[name] for r in fair if r.rows[name]["arm_goal_free"]]))
        for kind in SHAPES:
            emit("avoidance_by_shape", configuration=name, shape=kind,
                 **summary([r.rows[name] for r in fair if r.shape == kind]))
        unfair = [r.rows[name] for r in results if not r.fair]
        emit("avoidance_unfair", configuration=name, **summary(unfair))


if __name__ == "__main__":
    main()
