"""The default coupling model: learnt from the default generated demo set.

One command rebuilds it (``make model`` = ``dmp-oa make-model``), bit for bit
with the same library versions: the demo set is generated from a fixed seed and
learning has no other randomness (other numpy / scipy / numba versions change the
summation order, which the corrective iterations amplify: 1.5 % of the weights).

The set is ``workspace_demos``: 4 subjects x 60 random scenes over the iiwa
workspace, all four shapes in random poses and sizes, on and beside the
path, passed over or around (240 obstacle trials, every 5th held out). The
model is the neural term (``coupling.neural``; the network's Adam training has
a fixed seed): on the 48 held-out trials the term alone keeps clear of 41 of
the obstacles the demonstrations kept clear of, the thesis' linear basis
(shared, three corrective iterations, ``LINEAR_OPTIONS``) of 31 (docs/learning.md).
Both are learnt on the obstacles grown by the controller's ``obstacle_inflation``,
as its coupling term sees them.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from dmp_obstacle_avoidance.common.paths import data_dir

DEMO_OPTIONS = {"seed": 0, "n_subjects": 4, "scenes_per_subject": 60,
                "shapes": ("sphere", "ellipsoid", "cylinder", "box")}
#: the neural term (``learning.neural_fit``), learnt on the obstacles grown by the controller's
#: ``obstacle_inflation``, as its coupling term sees them (docs/learning.md: the linear one on the
#: same held-out trials touches 17-22 of 48 alone, the neural one 7)
LEARN_OPTIONS = {"model": "neural", "hidden": [64, 64], "corrective_iterations": 3, "obstacle_inflation": 0.04}
#: the thesis' linear basis, as ``dmp-oa learn --model linear`` learns it (the baseline it is compared with)
LINEAR_OPTIONS = {"method": "ridge", "structure": "shared", "corrective_iterations": 3, "obstacle_inflation": 0.04}
HELD_OUT_EVERY = 5   # every 5th obstacle trial is kept out, so `dmp-oa evaluate` scores unseen trials


def default_demos_dir() -> Path:
    return data_dir() / "demos" / "workspace"   # not "default": that name held the fig. 7.3 set


def build_default_model(out: Optional[Path] = None, demos: Optional[Path] = None,
                        progress: Optional[Callable[[str], None]] = None) -> Path:
    """Generate the default demo set (when missing), learn, save ``out``."""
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
    _, model = learn_default(train, say)
    options = {**DEMO_OPTIONS, "shapes": list(DEMO_OPTIONS["shapes"])}
    return model.save(out, metadata={"demos": "workspace", "demo_options": options, "held_out_every": HELD_OUT_EVERY})


def learn_default(train, progress=None, options: Optional[dict] = None):
    """``(dmp, model)`` learnt from ``train`` with ``options`` (default ``LEARN_OPTIONS``; a
    ``"model": "neural"`` entry picks the neural learner, else the linear one)."""
    from dmp_obstacle_avoidance.coupling.neural import NeuralConfig
    from dmp_obstacle_avoidance.learning.coupling_fit import learn_coupling
    from dmp_obstacle_avoidance.learning.neural_fit import learn_neural_coupling
    options = dict(LEARN_OPTIONS if options is None else options)
    if options.pop("model", "linear") == "neural":
        config = NeuralConfig(hidden=options.pop("hidden", [64, 64]))
        dmp, model, _ = learn_neural_coupling(train, config, progress=progress, **options)
    else:
        dmp, model, _, _ = learn_coupling(train, progress=progress, **options)
    return dmp, model


def ensure_default_model(progress: Optional[Callable[[str], None]] = None) -> Path:
    """The default model's path, learning it first when it is missing."""
    from dmp_obstacle_avoidance.coupling.model_files import default_model_path
    path = default_model_path()
    if not path.is_file():
        if progress:
            progress(f"no default model at {path}: learning it (about two minutes)")
        build_default_model(path, progress=progress)
    return path
