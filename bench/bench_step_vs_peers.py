"""One control tick, ours against the peers, in one run (JSON lines).

* ours, ``controller_tick``: ReactiveController.tick with the shipped default
  model (615 regressors, the learnt C_t of eq. 5.4a) plus the safety filter and
  setpoint limits -- what the 1 kHz node does per tick: the compiled kernel
  (the default backend), and the numpy reference for comparison; also with the
  hand-tuned eq. 5.1b term.
* ours, ``controller_tick_learnt_arm_rows``: the same with the measured iiwa (joint states at
  250 Hz, their update included in the ticks they fall on) and the spheres beside its forearm,
  so that every tick has the links' barrier rows.
* ours, ``dmp_step_pastor``: DMP.step with the Pastor steering term (eq. 4.1f),
  the same work as the peers do.
* movement_primitives 0.9.1: ``DMP.step`` with ``CouplingTermObstacleAvoidance3D``
  (one term per obstacle, summed), ``euler-cython`` and ``euler`` step functions.
* pydmps 0.2: ``DMPs_discrete.step`` with the Pastor term as external force
  (pydmps has no obstacle coupling of its own).

1 and 10 spherical obstacles near the path. Peers are bench-only dependencies
(``requirements-bench.txt``); the package never imports them.
Run: ``.venv/bin/python bench/bench_step_vs_peers.py``.
"""
import math

import numpy as np
from _common import emit, stats, ticker, time_call

from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.coupling import steering_term
from dmp_obstacle_avoidance.dmp import DMP
from dmp_obstacle_avoidance.coupling.model_files import default_model_path
from dmp_obstacle_avoidance.geometry.shapes import Sphere

START, GOAL = np.array([0.5, -0.3, 0.5]), np.array([0.5, 0.3, 0.5])
DT = 0.001
REPEATS = 3000


def obstacles(n):
    return [np.array([0.48 + 0.01 * i, -0.1 + 0.03 * i, 0.47]) for i in range(n)]


def ours_controller(n, coupling="learnt", backend="compiled"):
    if coupling == "learnt":
        dmp, model = build_coupling()[:2]  # the node's default: the learnt model (all four shapes)
    else:
        dmp, model = None, None  # the controller's default: hand-tuned eq. 5.1b
    c = ReactiveController(dmp=dmp, coupling=model,
                           config=ControllerConfig(movement_duration=1000.0, backend=backend))
    assert c.warm_up() == backend
    c.update_measurement(START, None, 0.0)
    for i, centre in enumerate(obstacles(n)):
        c.upsert_obstacle(i, Sphere(centre, 0.04), 0.0)
    c.set_goal(GOAL)
    return ticker(c, DT)


def ours_controller_arm(n, joint_state_every=4):
    """The shipped controller with the measured iiwa: joint states at the default posture every
    ``joint_state_every`` ticks (250 Hz at 1 kHz, as the simulator publishes them), ``n`` spheres
    beside the forearm and the wrist, so that the links' rows are in every tick. The joint-state
    update (one pinocchio pass, the maps, the witness points) is part of the ticks it falls on."""
    from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q
    dmp, model = build_coupling()[:2]
    c = ReactiveController(dmp=dmp, coupling=model, config=ControllerConfig(movement_duration=1000.0))
    assert c.warm_up() == "compiled"
    arm = c.measured_arm
    names, q = arm.joint_names, list(DEFAULT_Q)
    c.update_joint_state(names, q, 0.0)
    ee = arm.ee_position.copy()
    c.update_measurement(ee, None, 0.0)
    forearm = 0.5 * (arm.starts[8] + arm.ends[8])
    for i in range(n):
        c.upsert_obstacle(i, Sphere(forearm + np.array([0.0, 0.13 + 0.02 * i, 0.0]), 0.04), 0.0)
    c.set_goal(ee + np.array([0.0, -0.3, 0.0]))
    clock = {"t": 0.0, "i": 0}

    def tick():
        clock["t"] += DT
        clock["i"] += 1
        if clock["i"] % joint_state_every == 0:
            c.update_joint_state(names, q, clock["t"])
        sp = c.tick(clock["t"], DT)
        c.update_measurement(sp.position, sp.velocity, clock["t"])
    tick()
    assert len(c.current_link_rows()) >= n, "no link rows: the bench would not measure them"
    return tick


def ours_pastor(n):
    dmp = DMP.minimum_jerk(1.0)
    state = dmp.start(START, GOAL, tau=1000.0)
    centres = obstacles(n)

    def tick():
        c = np.zeros(3)
        for o in centres:
            c += steering_term(state.y, state.yd, o)
        dmp.step(state, DT, c)
    return tick


def mp_step(n, step_function):
    from movement_primitives.dmp import DMP as MpDMP
    from movement_primitives.dmp import CouplingTermObstacleAvoidance3D

    class Summed:  # movement_primitives takes one coupling term: sum one per obstacle
        def __init__(self, terms):
            self.terms = terms

        def coupling(self, y, yd):
            cd, cdd = self.terms[0].coupling(y, yd)
            for term in self.terms[1:]:
                cd2, cdd2 = term.coupling(y, yd)
                cd, cdd = cd + cd2, cdd + cdd2
            return cd, cdd

    dmp = MpDMP(n_dims=3, execution_time=1000.0, dt=DT, n_weights_per_dim=50, int_dt=DT)
    dmp.configure(start_y=START, goal_y=GOAL)
    terms = [CouplingTermObstacleAvoidance3D(o) for o in obstacles(n)]
    coupling = terms[0] if n == 1 else Summed(terms)
    state = {"y": START.copy(), "yd": np.zeros(3)}

    def tick():
        state["y"], state["yd"] = dmp.step(state["y"], state["yd"], coupling_term=coupling,
                                           step_function=step_function)
    return tick


def pydmps_step(n):
    from pydmps.dmp_discrete import DMPs_discrete
    dmp = DMPs_discrete(n_dmps=3, n_bfs=50, dt=DT, y0=START, goal=GOAL, ay=np.full(3, 25.0))
    dmp.reset_state()
    centres = obstacles(n)

    def pastor(y, yd, o, gamma=1000.0, beta=20.0 / math.pi):
        v = o - y
        speed = np.linalg.norm(yd)
        if speed < 1e-9:
            return np.zeros(3)
        axis = np.cross(v, yd)
        norm = np.linalg.norm(axis)
        if norm < 1e-12:
            return np.zeros(3)
        axis /= norm
        rotated = np.cross(axis, yd)  # yd is orthogonal to axis: Rodrigues at pi/2
        theta = math.acos(max(-1.0, min(1.0, float(v @ yd) / (np.linalg.norm(v) * speed))))
        return gamma * rotated * theta * math.exp(-beta * theta)

    def tick():
        force = np.zeros(3)
        for o in centres:
            force += pastor(dmp.y, dmp.dy, o)
        dmp.step(tau=1.0 / 1000.0, external_force=force)  # pydmps tau is a speed factor: 1000 s movement
    return tick


def main():
    if not default_model_path().is_file():
        raise SystemExit(f"no default model at {default_model_path()}: run `make model`")
    medians = {}
    for n in (1, 10):
        results = {"ours_controller_tick_learnt": stats(time_call(ours_controller(n), REPEATS)),
                   "ours_controller_tick_hand_tuned": stats(time_call(ours_controller(n, "hand_tuned"), REPEATS)),
                   "ours_controller_tick_learnt_arm_rows": stats(time_call(ours_controller_arm(n), REPEATS)),
                   "ours_controller_tick_learnt_numpy_reference":
                       stats(time_call(ours_controller(n, backend="numpy"), REPEATS)),
                   "ours_dmp_step_pastor": stats(time_call(ours_pastor(n), REPEATS))}
        peers = {}
        try:
            peers["movement_primitives_euler_cython"] = stats(time_call(mp_step(n, "euler-cython"), REPEATS))
            peers["movement_primitives_euler_python"] = stats(time_call(mp_step(n, "euler"), REPEATS))
        except ImportError as exc:
            emit("step_vs_peers_skip", peer="movement_primitives", reason=str(exc))
        try:
            peers["pydmps"] = stats(time_call(pydmps_step(n), REPEATS))
        except ImportError as exc:
            emit("step_vs_peers_skip", peer="pydmps", reason=str(exc))
        for name, s in {**results, **peers}.items():
            emit("step_vs_peers", obstacles=n, implementation=name, **s)
            medians[(name, n)] = s["median_us"]
        for ours, s in results.items():
            for peer, p in peers.items():
                emit("step_vs_peers_ratio", obstacles=n, ours=ours, peer=peer,
                     peer_over_ours=round(p["median_us"] / s["median_us"], 2))
    # the headline figures (ours against the cython peer), from the medians of this run
    cython = medians.get(("movement_primitives_euler_cython", 1))
    for kind in ("learnt", "hand_tuned", "learnt_arm_rows"):
        one, ten = medians[(f"ours_controller_tick_{kind}", 1)], medians[(f"ours_controller_tick_{kind}", 10)]
        emit("step_acceptance", coupling=kind, ours_1_obstacle_us=one, ours_10_obstacles_us=ten,
             ten_over_one=round(ten / one, 2), ten_over_one_target=3.0,
             ours_over_mp_euler_cython=None if cython is None else round(one / cython, 3),
             ours_over_mp_target=0.5)


if __name__ == "__main__":
    main()
