"""Would a committed side of passage stop the neural term's under-swerving? (JSON lines)

``docs/learning.md`` traces part of the neural term's error to the demonstrator's close
calls: scenes a few millimetres apart passed on different sides, which a least-squares
fit of a reactive term averages. This bench tests that explanation directly, on the
default workspace set (every 5th obstacle trial held out), with the shipped structure
and training (``coupling.neural``, ``learning.neural_fit``: 64 x 64 ``tanh``,
the targets' curvature with weights ``s^2``, three corrective iterations, obstacles
grown by 4 cm), in one of three forms:

* ``--inputs base``: the shipped 14 inputs;
* ``--inputs side``: three more, the side the demonstration passed on (over, left or
  right of its straight path, from the path's largest deviation), as a unit vector in
  the local frame. Training feeds each trial's own side. Judged two ways: the
  demonstrated side given (``oracle``: what a perfect commitment could reach), and
  the side chosen once per trial by a classifier (scikit-learn's ``MLPClassifier``, 32
  ``tanh``) when the speed first passes 5 cm/s, then held: on the 14 inputs
  (``classifier_velocity_frame``), or on the obstacle seen from the straight line to
  the goal (``classifier_goal_line``: its centre in that line's frame, how far it
  reaches over, left and right of the line, the distance to the goal), trained on
  every 10th state of each demonstration past 5 cm/s.
* ``--inputs start``: three more, the movement's start seen from the current state in the local
  frame (the DMP knows its start; the demonstrator plans its detour on the straight path from
  it). Judged with the trial's own start.

Each trial is unrolled through the DMP alone (``DMP.rollout``, 2 ms steps for 1.3 tau;
the corrective iterations' unroll, 4 ms), the term alone, no barrier: touched (of the
obstacles the demonstration kept clear), the share of trials keeping at least half
the demonstrated clearance, NMSE per axis against the demonstration.

    .venv/bin/python bench/bench_side_commitment.py --inputs base|side|start   (10-15 min each)
"""
import argparse
import time
import warnings

import numpy as np
from _common import emit
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPClassifier, MLPRegressor

from dmp_obstacle_avoidance.coupling.neural import NeuralConfig, local_frames, obstacle_inputs
from dmp_obstacle_avoidance.dmp import derivatives
from dmp_obstacle_avoidance.geometry.shapes import min_signed_distance
from dmp_obstacle_avoidance.learning.coupling_fit import baseline_dmp, coupling_targets
from dmp_obstacle_avoidance.learning.default_model import DEMO_OPTIONS, LEARN_OPTIONS, default_demos_dir
from dmp_obstacle_avoidance.learning.demonstrations import load_demo_set
from dmp_obstacle_avoidance.learning.workspace_demos import detour_directions, generate_workspace_demo_set

SIDES = ("over", "left", "right")
COMMIT_SPEED = 0.05   # m/s: the classifier chooses when the speed first passes this
GAIN = 100.0          # the corrective iterations' return gain (learning.neural_fit's default)
CONFIG = NeuralConfig().validate()


def demonstrated_side(trial):
    """Index into SIDES of the side the demonstration passed on, and the three directions."""
    y = derivatives(trial.t, trial.y)[0]
    directions = detour_directions(y[0], y[-1])
    axis = (y[-1] - y[0]) / np.linalg.norm(y[-1] - y[0])
    offset = y - y[0]
    deviation = offset - np.outer(offset @ axis, axis)
    widest = deviation[np.argmax(np.linalg.norm(deviation, axis=1))]
    return int(np.argmax([widest @ directions[s] for s in SIDES])), directions


def goal_line_features(Y, obstacle, goal):
    """The obstacle from the straight line to the goal, per state (T, 7): its centre in the
    line's frame (x along it, z the world's up across it), its reach over (+z), left (+y) and
    right (-y) of the line, the distance to the goal."""
    Y = np.atleast_2d(Y)
    x, y, z, distance = local_frames(goal - Y, np.asarray(CONFIG.up_axis))
    centre = obstacle.center - Y
    columns = [np.einsum("ij,ij->i", centre, axis) for axis in (x, y, z)]
    columns += [np.einsum("ij,ij->i", centre, n) + obstacle.support(n) for n in (z, y, -y)]
    return np.column_stack(columns + [distance])


def commit_features(kind, Y, YD, obstacle, goal, tau):
    if kind == "classifier_velocity_frame":
        return obstacle_inputs(CONFIG, Y, YD, obstacle, goal, tau)[0]
    return goal_line_features(Y, obstacle, goal)


class Inputs:
    """The shipped inputs, and with ``kind`` ``side`` or ``start`` three more from ``extra``: the side's
    unit vector, or the movement's start point, in the local frame."""

    def __init__(self, kind: str):
        self.kind = kind
        self.with_side = kind == "side"

    def __call__(self, Y, YD, obstacle, goal, tau, extra):
        X, scale, ay, az, ax = obstacle_inputs(CONFIG, Y, YD, obstacle, goal, tau)
        if self.kind != "base":
            fx, fy, fz, _ = local_frames(YD - obstacle.velocity, np.asarray(CONFIG.up_axis))
            if self.kind == "side":
                X = np.column_stack([X, fy @ extra, fz @ extra, fx @ extra])
            else:
                towards = extra - np.atleast_2d(Y)
                X = np.column_stack([X] + [np.einsum("ij,ij->i", towards, f) for f in (fy, fz, fx)])
        return X, scale, ay, az, ax


class Samples:
    def __init__(self, inputs):
        self.inputs, self.X, self.K, self.W = inputs, [], [], []

    def add(self, Y, YD, C, obstacle, goal, tau, extra):
        X, s, ay, az, ax = self.inputs(Y, YD, obstacle, goal, tau, extra)
        keep = s > 0
        if np.any(keep):
            k = np.column_stack([np.einsum("ij,ij->i", C[keep], a[keep]) for a in (ay, az, ax)]) / s[keep, None]
            self.X.append(X[keep])
            self.K.append(np.clip(k, -CONFIG.curvature_max, CONFIG.curvature_max))
            self.W.append(s[keep] ** 2)

    def arrays(self):
        X, K, W = np.vstack(self.X), np.vstack(self.K), np.concatenate(self.W)
        useful = W > (1e-4 * np.median(W)) ** 2
        return X[useful], K[useful], W[useful] / W[useful].mean()


class Network:
    """``learning.neural_fit.NetworkFit``'s training, for any input count."""

    def __init__(self):
        self.mlp = MLPRegressor(hidden_layer_sizes=tuple(LEARN_OPTIONS["hidden"]), activation="tanh", alpha=1e-4,
                                batch_size=512, max_iter=30, tol=1e-6, n_iter_no_change=1000, random_state=0,
                                warm_start=True)
        self.mean = None

    def fit(self, X, K, W):
        self.mlp.batch_size = int(np.clip(len(X) // 50, 32, 512))
        if self.mean is None:
            self.mean, self.scale = X.mean(0), np.maximum(X.std(0), 1e-6)
            self.out = max(float(np.sqrt(np.average(K * K, axis=0, weights=W).mean())), 1e-6)
        else:
            self.mlp.max_iter = 10
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            self.mlp.fit((X - self.mean) / self.scale, K / self.out, sample_weight=W)

    def __call__(self, X):
        a = (X - self.mean) / self.scale
        for w, b in zip(self.mlp.coefs_[:-1], self.mlp.intercepts_[:-1]):
            a = np.tanh(a @ w + b)
        return (a @ self.mlp.coefs_[-1] + self.mlp.intercepts_[-1]) * self.out


def unroll(dmp, net, inputs, tt, obstacle, side_at, dt, duration_factor):
    """The term alone through the DMP, with the shipped safety (orthogonal projection, norm 200)."""
    def term(t, y, yd):
        X, s, ay, az, ax = inputs(y[None], yd[None], obstacle, tt.goal, tt.tau, side_at(y, yd))
        if not s[0] > 0:
            return np.zeros(3)
        k = np.clip(net(X)[0], -CONFIG.curvature_max, CONFIG.curvature_max)
        C = s[0] * (k[0] * ay[0] + k[1] * az[0] + k[2] * ax[0])
        speed = np.linalg.norm(yd)
        if speed > 1e-9:
            C = C - (C @ yd / speed) * yd / speed
        size = np.linalg.norm(C)
        return C * (200.0 / size) if size > 200.0 else C
    return dmp.rollout(dt=dt, y0=tt.y[0], goal=tt.goal, tau=tt.tau, coupling=term, duration=duration_factor * tt.tau)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--inputs", choices=["base", "side", "start"], default="side")
    args = parser.parse_args()
    begin = time.perf_counter()
    inputs = Inputs(args.inputs)
    inflation = LEARN_OPTIONS["obstacle_inflation"]
    folder = default_demos_dir()
    if not (folder / "manifest.yaml").is_file():
        generate_workspace_demo_set(folder, **DEMO_OPTIONS)
    train, held = load_demo_set(folder).split(5)
    dmp = baseline_dmp(train)
    grown = {**dict(zip(map(id, train.with_obstacles()), train.grown(inflation).with_obstacles())),
             **dict(zip(map(id, held.with_obstacles()), held.grown(inflation).with_obstacles()))}
    trials = [tr for tr in train.with_obstacles() if len(tr.obstacles) == 1]
    targets = [coupling_targets(dmp, grown[id(tr)]) for tr in trials]
    labels = [demonstrated_side(tr) for tr in trials]
    # what each trial's three more inputs come from: its side's direction, or its start
    extras = [directions[SIDES[k]] for k, directions in labels] if args.inputs != "start" else [tt.y[0] for tt in targets]
    samples = Samples(inputs)
    for tt, extra in zip(targets, extras):
        samples.add(tt.y, tt.yd, tt.target, tt.trial.obstacles[0], tt.goal, tt.tau, extra)
    net = Network()
    net.fit(*samples.arrays())
    for _ in range(LEARN_OPTIONS["corrective_iterations"]):
        for tt, extra in zip(targets, extras):
            obstacle = tt.trial.obstacles[0]
            run = unroll(dmp, net, inputs, tt, obstacle, lambda y, yd, s=extra: s, 0.004, 1.0)
            if not np.all(np.isfinite(run.y)):
                continue
            at = lambda a: np.column_stack([np.interp(run.t, tt.t, a[:, j]) for j in range(3)])
            C = at(tt.target) + tt.tau ** 2 * (GAIN * (at(tt.y) - run.y) + 2 * np.sqrt(GAIN) * (at(tt.yd) - run.yd))
            samples.add(run.y, run.yd, C, obstacle, tt.goal, tt.tau, extra)
        net.fit(*samples.arrays())
    classifiers = {}
    if inputs.with_side:
        for kind, window in (("classifier_velocity_frame", lambda first: slice(first, first + 30, 3)),
                             ("classifier_goal_line", lambda first: slice(first, None, 10))):
            X, y = [], []
            for tt, (k, _) in zip(targets, labels):
                at = window(int(np.argmax(np.linalg.norm(tt.yd, axis=1) > COMMIT_SPEED)))
                X.append(commit_features(kind, tt.y[at], tt.yd[at], tt.trial.obstacles[0], tt.goal, tt.tau))
                y += [k] * len(X[-1])
            X = np.vstack(X)
            mean, scale = X.mean(0), np.maximum(X.std(0), 1e-6)
            classifiers[kind] = (MLPClassifier(hidden_layer_sizes=(32,), activation="tanh", alpha=1e-3,
                                               max_iter=3000, random_state=0).fit((X - mean) / scale, y), mean, scale)
    learn_seconds = time.perf_counter() - begin
    judged = ["oracle", *classifiers] if inputs.with_side else (["start"] if args.inputs == "start" else ["none"])
    for split, chosen in (("held_out", held.with_obstacles()), ("training_every_4th", train.with_obstacles()[::4])):
        for side_from in judged:
            touched, half, agree, nmse = 0, [], 0, []
            for trial in chosen:
                seen = grown[id(trial)].obstacles[0]
                tt = coupling_targets(dmp, trial)
                shown, directions = demonstrated_side(trial)
                held_side = {}

                def side_at(y, yd):
                    if side_from == "none":
                        return np.zeros(3)
                    if side_from == "start":
                        return tt.y[0]
                    if side_from == "oracle":
                        held_side["k"] = shown
                    elif "k" not in held_side:
                        if np.linalg.norm(yd) < COMMIT_SPEED:
                            return np.zeros(3)
                        model, mean, scale = classifiers[side_from]
                        X = commit_features(side_from, y[None], yd[None], seen, tt.goal, tt.tau)
                        held_side["k"] = int(model.predict((X - mean) / scale)[0])
                    return directions[SIDES[held_side["k"]]]
                run = unroll(dmp, net, inputs, tt, seen, side_at, 0.002, 1.3)
                clearance = float(min_signed_distance(trial.obstacles, run.y).min())
                demo = float(min_signed_distance(trial.obstacles, tt.y).min())
                touched += int(clearance <= 0 < demo)
                half.append(clearance >= 0.5 * demo)
                agree += int(held_side.get("k", -1) == shown)
                y = np.column_stack([np.interp(tt.t, run.t, run.y[:, j]) for j in range(3)])
                nmse.append(((y - tt.y) ** 2).mean(0) / np.maximum(tt.y.var(0), 1e-12))
            emit("side_commitment", inputs=args.inputs, side_from=side_from, trials_from=split, trials=len(chosen),
                 touched=touched, half_clearance_share=round(float(np.mean(half)), 3),
                 side_as_demonstrated=agree if inputs.with_side else None,
                 nmse_median=[round(float(v), 4) for v in np.median(nmse, axis=0)],
                 learn_seconds=round(learn_seconds, 1))


if __name__ == "__main__":
    main()
