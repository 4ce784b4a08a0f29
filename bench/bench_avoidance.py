"""Avoidance quality over seeded random scenes (JSON lines).

Every scene: a start and goal in the iiwa's workspace, a duration, one obstacle
(sphere, ellipsoid, box or cylinder; 3-10 cm; appearing at 0-25 % of the
movement, >= 5 cm from the hand then; a quarter of them moving across the
path) placed so that the *nominal* path (no coupling) runs into it. Per coupling, over all scenes:
success rate (no contact and goal within 1 cm), minimum clearance, path-length
overhead over the nominal path, peak acceleration -- reported together,
because a large enough steering gain always avoids; what matters is avoiding
with a small detour and bounded acceleration.

Couplings: the shipped learnt model (cylinders routed to the hand-tuned term,
as the controller does) and the learnt model alone; hand-tuned eq. 5.1b
(thesis gammas 1000/1000/10 and the controller's 4000/4000/40); the Pastor
steering term alone (eq. 4.1f, obstacle centre) at gains 500-4000.

Offline with ``dmp-oa rollout``'s unroller (``--scenes``, default 200), then a
smaller set through the simulator with all three nodes (``--sim-scenes``,
default 5; learnt, hand-tuned, none).
Run: ``.venv/bin/python bench/bench_avoidance.py [--scenes 200] [--sim-scenes 5]``.
"""
import argparse
import tempfile
from pathlib import Path

import numpy as np
import yaml
from _common import emit

from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety, steering_term
from dmp_obstacle_avoidance.coupling.model_files import default_model_path, load_model_file, route_by_shape
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere
from dmp_obstacle_avoidance.coupling.unroll import unroll_scene
from dmp_obstacle_avoidance.geometry.scenes import Scene, TimedObstacle

SHAPES = ("sphere", "ellipsoid", "box", "cylinder")


def make_obstacle(kind, centre, size, velocity):
    if kind == "sphere":
        return Sphere(centre, size, velocity=velocity)
    if kind == "ellipsoid":
        return Ellipsoid(centre, [size, 0.7 * size, 1.2 * size], velocity=velocity)
    if kind == "box":
        return Box(centre, [2 * size, 1.6 * size, 1.4 * size], velocity=velocity)
    return Cylinder(centre, 0.7 * size, 0.5, velocity=velocity)


def random_scenes(n, seed, dmp, box=((0.40, -0.35, 0.38), (0.65, 0.35, 0.58))):
    """``n`` scenes whose nominal path runs into the obstacle."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array(box[0]), np.array(box[1])
    scenes = []
    while len(scenes) < n:
        start, goal = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if np.linalg.norm(goal - start) < 0.3:
            continue
        duration = float(rng.uniform(1.0, 3.0))
        nominal = dmp.rollout(dt=0.004, y0=start, goal=goal, tau=duration, duration=duration)
        kind = SHAPES[len(scenes) % 4]
        size = float(rng.uniform(0.03, 0.10))
        k = int(rng.uniform(0.35, 0.65) * len(nominal.t))
        appear = float(rng.uniform(0.0, 0.25) * duration)
        moving = rng.uniform() < 0.25
        velocity = np.zeros(3)
        centre = nominal.y[k] + rng.normal(0.0, 0.3 * size, 3)
        if moving:  # crosses the path: starts off to one side, reaches the path at the nominal time
            side = np.cross([0.0, 0.0, 1.0], goal - start)
            side /= np.linalg.norm(side)
            speed = float(rng.uniform(0.05, 0.15))
            velocity = -speed * side
            centre = centre + speed * (nominal.t[k] - appear) * side
        timed = TimedObstacle(make_obstacle(kind, centre, size, velocity), appear)
        scene = Scene(start, goal, duration, [timed], name=f"random_{len(scenes)}")
        hits = clearance_along(timed, nominal.t, nominal.y).min() < 0
        # reactive, not clairvoyant: at its appearance the obstacle is >= 5 cm from the hand
        at_appear = nominal.y[np.searchsorted(nominal.t, appear).clip(max=len(nominal.t) - 1)]
        if hits and timed.at(appear).signed_distance(at_appear) > 0.05 \
                and timed.at(duration).signed_distance(goal) > 0.03:
            scenes.append(scene)
    return scenes


def clearance_along(timed, t, y):
    """Signed distance of each ``y[i]`` to ``timed`` at ``t[i]`` (inf while absent), in one batch:
    a constant-velocity obstacle at ``t`` is the one at ``appear`` shifted by ``v (t - appear)``."""
    present = (t >= timed.appear) & (t < timed.vanish)
    out = np.full(len(t), np.inf)
    if np.any(present):
        shifted = y[present] - np.outer(t[present] - timed.appear, timed.obstacle.velocity)
        out[present] = timed.obstacle.signed_distance(shifted)
    return out


class Pastor:
    """The steering term alone, at the obstacle centre (the baseline of ch. 4)."""

    def __init__(self, gamma):
        self.gamma = gamma

    def __call__(self, t, y, yd, obstacles, goal=None, tau=1.0):
        c = np.zeros(3)
        for ob in obstacles:
            c += steering_term(y, yd, ob.center, gamma=self.gamma)
        return c


def path_metrics(scene, traj, nominal_length):
    finite = np.all(np.isfinite(traj.y))
    clearance = min(float(clearance_along(timed, traj.t, traj.y).min()) for timed in scene.obstacles) \
        if finite else -np.inf
    goal_error = float(np.linalg.norm(traj.y[-1] - scene.goal)) if finite else np.inf
    length = float(np.linalg.norm(np.diff(traj.y, axis=0), axis=1).sum()) if finite else np.inf
    peak = float(np.linalg.norm(traj.ydd, axis=1).max()) if finite else np.inf
    return {"success": bool(clearance > 0 and goal_error < 0.01), "clearance": clearance,
            "overhead": length / nominal_length - 1.0, "peak_acc": peak}


def summarise(rows):
    ok = [r for r in rows if r["success"]]
    return {"scenes": len(rows), "success_rate": round(len(ok) / len(rows), 3),
            "min_clearance_mm_median": round(1000 * float(np.median([r["clearance"] for r in rows])), 1),
            "min_clearance_mm_worst": round(1000 * float(min(r["clearance"] for r in rows)), 1),
            "path_overhead_pct_median": round(100 * float(np.median([r["overhead"] for r in rows])), 2),
            "path_overhead_pct_of_successes": round(100 * float(np.median([r["overhead"] for r in ok])), 2)
            if ok else None,
            "peak_acc_median": round(float(np.median([r["peak_acc"] for r in rows])), 2),
            "peak_acc_p95": round(float(np.percentile([r["peak_acc"] for r in rows], 95)), 2)}


def offline(n_scenes, seed, model_path=None, only_learnt=False):
    dmp, learnt = load_model_file(model_path or default_model_path())
    safety = CouplingSafety(max_norm=100.0, project_orthogonal=True)
    hand = CouplingModel.hand_tuned(safety=safety)
    couplings = {
        "learnt (shipped: cylinders hand-tuned)": route_by_shape(learnt, hand),
        "learnt alone": learnt,
        "hand-tuned 5.1b gamma 1000": hand,
        "hand-tuned 5.1b gamma 4000": CouplingModel.hand_tuned(gamma=(4000.0, 4000.0, 40.0), safety=safety),
        **{f"Pastor gamma {g:g}": Pastor(g) for g in (500.0, 1000.0, 2000.0, 4000.0)},
        "none": None,
    }
    if only_learnt:
        couplings = {k: v for k, v in couplings.items() if k.startswith("learnt")}
    scenes = random_scenes(n_scenes, seed, dmp)
    rows = {name: [] for name in couplings}
    for scene in scenes:
        nominal = unroll_scene(dmp, None, scene, dt=0.002)
        nominal_length = float(np.linalg.norm(np.diff(nominal.y, axis=0), axis=1).sum())
        for name, model in couplings.items():
            traj = unroll_scene(dmp, model, scene, dt=0.002, settle=1.0 + 0.5 * scene.duration)
            row = path_metrics(scene, traj, nominal_length)
            row["shape"] = scene.obstacles[0].obstacle.kind
            rows[name].append(row)
    for name, r in rows.items():
        emit("avoidance_offline", coupling=name, seed=seed, **summarise(r))
        for kind in SHAPES:
            per = [x for x in r if x["shape"] == kind]
            emit("avoidance_offline_by_shape", coupling=name, shape=kind,
                 success_rate=round(sum(x["success"] for x in per) / len(per), 3), scenes=len(per))


def through_simulator(n_scenes, seed):
    from dmp_obstacle_avoidance.dmp import DMP
    from dmp_obstacle_avoidance.tools.system_run import DemoSystem, analyse
    dmp, _ = load_model_file(default_model_path())
    scenes = random_scenes(n_scenes, seed + 1, dmp, box=((0.45, -0.30, 0.42), (0.60, 0.30, 0.52)))
    rows = {c: [] for c in ("learnt", "hand_tuned", "none")}
    with tempfile.TemporaryDirectory() as tmp:
        for scene in scenes:
            timed = scene.obstacles[0]
            entry = {**timed.obstacle.to_dict(), "appear": timed.appear}
            path = Path(tmp) / f"{scene.name}.yaml"
            path.write_text(yaml.safe_dump({"start": scene.start.tolist(), "goal": scene.goal.tolist(),
                                            "duration": scene.duration, "obstacles": [entry]}))
            nominal = DMP.minimum_jerk(1.0).rollout(dt=0.002, y0=scene.start, goal=scene.goal, tau=scene.duration)
            nominal_length = float(np.linalg.norm(np.diff(nominal.y, axis=0), axis=1).sum())
            for coupling in rows:
                with DemoSystem(str(path), coupling, log_dir=Path(tmp) / "logs") as system:
                    system.run(timeout=90.0)
                    system.supervisor.stop_all()
                    result = analyse(system)
                moving = result.t >= 0
                ee = result.ee[moving]
                length = float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum())
                rows[coupling].append({"success": result.success, "clearance": result.min_clearance,
                                       "overhead": length / nominal_length - 1.0, "peak_acc": float("nan"),
                                       "contacts": result.contacts})
    for coupling, r in rows.items():
        s = summarise(r)
        s.pop("peak_acc_median"), s.pop("peak_acc_p95")
        emit("avoidance_simulator", coupling=coupling, seed=seed, arm_clearance=True,
             contacts_total=sum(x["contacts"] for x in r), **s)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--sim-scenes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model", help="a learnt model file instead of the default one (offline only)")
    parser.add_argument("--only-learnt", action="store_true", help="offline: the learnt couplings only")
    args = parser.parse_args()
    if not default_model_path().is_file():
        raise SystemExit(f"no default model at {default_model_path()}: run `make model`")
    offline(args.scenes, args.seed, args.model, args.only_learnt)
    if args.sim_scenes > 0:
        through_simulator(args.sim_scenes, args.seed)


if __name__ == "__main__":
    main()
