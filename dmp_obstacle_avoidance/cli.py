"""The ``dmp-oa`` command line.

``dmp-oa demo`` learns a DMP from the bundled demonstration, unrolls it
without and with an obstacle on its path (hand-tuned coupling of eq. 5.1b and
the Pastor term for comparison), prints the outcome and writes plots to
``out/demo/offline``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .paths import config_path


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
    from .coupling import CouplingModel, steering_term
    from .dmp import DMP
    from .obstacles import Sphere, min_signed_distance
    from . import plotting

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

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plotting.plot_paths(out / "path.png", demo=y, runs={k: v.y for k, v in runs.items()},
                        obstacles=[sphere], title="DMP with obstacle-avoidance coupling (offline)")
    plotting.plot_clearance(out / "clearance.png",
                            {k: (v.t, min_signed_distance([sphere], v.y)) for k, v in runs.items()})
    print(f"Wrote {out / 'path.png'} and {out / 'clearance.png'}")
    failed = summary["hand-tuned eq. 5.1b"][0] <= 0 or summary["hand-tuned eq. 5.1b"][1] > 0.01
    return 1 if failed else 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dmp-oa", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="learn, unroll through an obstacle, print the outcome, write plots")
    demo.add_argument("--demo", help="a t,x,y,z CSV demonstration (default: the bundled one)")
    demo.add_argument("--radius", type=float, default=0.06, help="sphere radius in metres")
    demo.add_argument("--out", default="out/demo/offline", help="output folder")
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (CliError, ValueError) as exc:
        print(f"dmp-oa {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
