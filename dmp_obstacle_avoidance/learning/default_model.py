"""The default coupling model: learnt from the default generated demo set.

One command rebuilds it (``make model`` = ``dmp-oa make-model``), bit for bit
with the same library versions: the demo set is generated from a fixed seed and
learning has no other randomness (other numpy / scipy / numba versions change the
summation order, which the corrective iterations amplify: 1.5 % of the weights).

The set is ``workspace_demos``: 4 subjects x 60 random scenes over the iiwa
workspace, all four shapes in random poses and sizes, on and beside the
path, passed over or around (240 obstacle trials, every 5th held out). The
structure is ``shared`` -- one gamma per vector feature for all axes, the form
of eq. 5.1b -- because the scenes' directions are random: a rotation-
equivariant model carries what one direction taught to the others, the
per-axis one does not (measured on the 48 held-out trials unrolled: 33
collide per axis, 19 shared, 14 with three corrective iterations).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from dmp_obstacle_avoidance.common.paths import data_dir

DEMO_OPTIONS = {"seed": 0, "n_subjects": 4, "scenes_per_subject": 60,
                "shapes": ("sphere", "ellipsoid", "cylinder", "box")}
LEARN_OPTIONS = {"method": "ridge", "structure": "shared", "corrective_iterations": 3}
HELD_OUT_EVERY = 5   # every 5th obstacle trial is kept out, so `dmp-oa evaluate` scores unseen trials


def default_demos_dir() -> Path:
    return data_dir() / "demos" / "workspace"   # not "default": that name held the fig. 7.3 set


def build_default_model(out: Optional[Path] = None, demos: Optional[Path] = None,
                        progress: Optional[Callable[[str], None]] = None) -> Path:
    """Generate the default demo set (when missing), learn, save ``out``."""
    from dmp_obstacle_avoidance.learning.coupling_fit import learn_coupling
    from dmp_obstacle_avoidance.learning.workspace_demos import generate_workspace_demo_set
    from dmp_obstacle_avoidance.learning.demonstrations import load_demo_set
    from dmp_obstacle_avoidance.coupling.model_files import default_model_path
    say = progress or (lambda message: None)
    out = Path(out) if out else default_model_path()
    demos = Path(demos) if demos else default_demos_dir()
    if not (demos / "manifest.yaml").is_file():
        say(f"generating the default demonstration set in {demos}")
        generate_workspace_demo_set(demos, **DEMO_OPTIONS)
    train, held = load_demo_set(demos).split(HELD_OUT_EVERY)
    say(f"learning from {len(train.with_obstacles())} obstacle trials "
        f"({len(held.trials)} held out), {LEARN_OPTIONS}")
    _, model, _, _ = learn_coupling(train, progress=say, **LEARN_OPTIONS)
    options = {**DEMO_OPTIONS, "shapes": list(DEMO_OPTIONS["shapes"])}
    return model.save(out, metadata={"demos": "workspace", "demo_options": options, "held_out_every": HELD_OUT_EVERY})


def ensure_default_model(progress: Optional[Callable[[str], None]] = None) -> Path:
    """The default model's path, learning it first when it is missing."""
    from dmp_obstacle_avoidance.coupling.model_files import default_model_path
    path = default_model_path()
    if not path.is_file():
        if progress:
            progress(f"no default model at {path}: learning it (about two minutes)")
        build_default_model(path, progress=progress)
    return path
