"""Demonstration sets (DESIGN.md section 3).

A folder with ``manifest.yaml``::

    trials:
      - file: s01_p0_fwd_baseline.csv
        kind: baseline            # baseline | obstacle
        subject: s01
        path: 0
        direction: forward        # forward | backward (to and fro, fig. 7.3)
        obstacles:                # obstacle trials: shape, pose, size
          - {shape: sphere, center: [0.5, 0.0, 0.5], radius: 0.06}

and CSV trials with the header ``t,x,y,z`` (seconds, metres). Sample rates
may be irregular; velocities and accelerations are derived with the
Savitzky-Golay differentiator of ``dmp.derivatives``. ``load_demo_set``
validates everything and reports each problem with its file and line.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import List, Optional

import numpy as np

from dmp_obstacle_avoidance.geometry.shapes import Obstacle, min_signed_distance, obstacle_from_dict

MIN_SAMPLES = 20


class DemonstrationError(ValueError):
    """A problem in a demonstration set: every message names the file (and line)."""


DemoError = DemonstrationError  # compatibility: the name before the system run's error got its own


@dataclass
class Trial:
    t: np.ndarray
    y: np.ndarray
    kind: str
    obstacles: List[Obstacle] = field(default_factory=list)
    subject: str = ""
    path: int = 0
    direction: str = "forward"
    mode: str = ""
    file: str = ""

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


@dataclass
class DemoSet:
    trials: List[Trial]
    root: Optional[Path] = None

    def baseline(self) -> List[Trial]:
        return [tr for tr in self.trials if tr.kind == "baseline"]

    def with_obstacles(self) -> List[Trial]:
        return [tr for tr in self.trials if tr.kind == "obstacle"]

    def colliding(self) -> List[Trial]:
        """The obstacle trials whose recorded hand passes through one of their obstacles."""
        return [tr for tr in self.with_obstacles() if float(min_signed_distance(tr.obstacles, tr.y).min()) <= 0.0]

    def require_avoidance(self) -> None:
        """Refuse (``DemonstrationError``) a set whose obstacle trials all pass through their
        obstacles: such demonstrations hold no avoidance to learn."""
        trials, hits = self.with_obstacles(), self.colliding()
        if trials and len(hits) == len(trials):
            where = self.root if self.root is not None else "the demonstration set"
            raise DemonstrationError(f"{where}: every obstacle trial ({len(trials)}) passes through its obstacle "
                                     f"(first: {hits[0].file}); there is no avoidance to learn from")

    def select_shapes(self, shapes) -> "DemoSet":
        """The baseline trials and the obstacle trials whose (first) obstacle has one
        of ``shapes``; the whole set when ``shapes`` is empty."""
        if not shapes:
            return self
        kept = [tr for tr in self.with_obstacles() if tr.obstacles[0].kind in shapes]
        return DemoSet(self.baseline() + kept, self.root)

    def grown(self, margin: float) -> "DemoSet":
        """The set with every obstacle grown by ``margin`` (``Obstacle.inflated``): the obstacles
        as a controller with ``obstacle_inflation = margin`` shows them to its coupling term."""
        if margin == 0.0:
            return self
        trials = [replace(tr, obstacles=[ob.inflated(margin) for ob in tr.obstacles]) for tr in self.trials]
        return DemoSet(trials, self.root)

    def split(self, held_out_every: int = 5):
        """(train, held-out): every n-th obstacle trial held out; baselines all train."""
        train, held = [], []
        for i, tr in enumerate(self.with_obstacles()):
            (held if i % held_out_every == held_out_every - 1 else train).append(tr)
        return DemoSet(self.baseline() + train, self.root), DemoSet(held, self.root)


def read_trial_csv(path: Path):
    """``(t, y)`` from a ``t,x,y,z`` CSV; ``DemonstrationError`` with file:line otherwise."""
    path = Path(path)
    if not path.is_file():
        raise DemonstrationError(f"{path}: file not found")
    rows = []
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or [h.strip() for h in header] != ["t", "x", "y", "z"]:
            raise DemonstrationError(f"{path}:1: header must be 't,x,y,z', got {header!r}")
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != 4:
                raise DemonstrationError(f"{path}:{lineno}: expected 4 values, got {len(row)}")
            try:
                values = [float(c) for c in row]
            except ValueError:
                raise DemonstrationError(f"{path}:{lineno}: not a number in {row!r}") from None
            if not all(math.isfinite(v) for v in values):
                raise DemonstrationError(f"{path}:{lineno}: NaN or inf in {row!r}")
            if rows and values[0] <= rows[-1][0]:
                raise DemonstrationError(f"{path}:{lineno}: time {values[0]} does not increase (previous {rows[-1][0]})")
            rows.append(values)
    if len(rows) < MIN_SAMPLES:
        raise DemonstrationError(f"{path}: {len(rows)} samples, at least {MIN_SAMPLES} needed")
    data = np.array(rows)
    return data[:, 0], data[:, 1:]


def write_trial_csv(path: Path, t, y):
    with open(path, "w") as fh:
        fh.write("t,x,y,z\n")
        for ti, yi in zip(t, y):
            fh.write(f"{ti:.5f},{yi[0]:.6f},{yi[1]:.6f},{yi[2]:.6f}\n")


def load_demo_set(folder) -> DemoSet:
    import yaml
    folder = Path(folder)
    manifest = folder / "manifest.yaml"
    if not manifest.is_file():
        raise DemonstrationError(f"{manifest}: manifest not found")
    try:
        data = yaml.safe_load(manifest.read_text())
    except yaml.YAMLError as exc:
        raise DemonstrationError(f"{manifest}: not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("trials"), list):
        raise DemonstrationError(f"{manifest}: needs a 'trials' list")
    trials = []
    for i, entry in enumerate(data["trials"]):
        where = f"{manifest}: trial {i}"
        if not isinstance(entry, dict) or "file" not in entry:
            raise DemonstrationError(f"{where}: needs a 'file'")
        kind = entry.get("kind", "")
        if kind not in ("baseline", "obstacle"):
            raise DemonstrationError(f"{where} ({entry['file']}): kind must be baseline or obstacle, got {kind!r}")
        obstacles = []
        for j, ob in enumerate(entry.get("obstacles") or []):
            try:
                obstacles.append(obstacle_from_dict(ob))
            except ValueError as exc:
                raise DemonstrationError(f"{where} ({entry['file']}), obstacle {j}: {exc}") from None
        if kind == "obstacle" and not obstacles:
            raise DemonstrationError(f"{where} ({entry['file']}): an obstacle trial needs obstacles")
        t, y = read_trial_csv(folder / entry["file"])
        trials.append(Trial(t=t - t[0], y=y, kind=kind, obstacles=obstacles, subject=str(entry.get("subject", "")),
                            path=int(entry.get("path", 0)), direction=str(entry.get("direction", "forward")),
                            mode=str(entry.get("mode", "")), file=str(entry["file"])))
    if not trials:
        raise DemonstrationError(f"{manifest}: no trials")
    return DemoSet(trials, folder)


def write_demo_set(folder, trials: List[Trial]) -> Path:
    import yaml
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for tr in trials:
        write_trial_csv(folder / tr.file, tr.t, tr.y)
        entry = {"file": tr.file, "kind": tr.kind, "subject": tr.subject, "path": tr.path,
                 "direction": tr.direction}
        if tr.mode:
            entry["mode"] = tr.mode
        if tr.obstacles:
            entry["obstacles"] = [ob.to_dict() for ob in tr.obstacles]
        entries.append(entry)
    (folder / "manifest.yaml").write_text(yaml.safe_dump({"trials": entries}, sort_keys=False))
    return folder
