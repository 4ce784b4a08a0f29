"""The controller's coupling, built from its parameters: the one place that
decides between an explicit model file, the default learnt model (with
untrained shapes routed to the hand-tuned term) and the hand-tuned eq. 5.1b
term. Used by the ``dmp_controller`` node, the CLI and the benches."""
from __future__ import annotations

from pathlib import Path
from typing import List, NamedTuple, Optional

from dmp_obstacle_avoidance.common.parameters import config_dataclass
from dmp_obstacle_avoidance.control.config import CONTROLLER
from dmp_obstacle_avoidance.coupling.model_files import ModelFileError, default_model_path, load_model
from dmp_obstacle_avoidance.coupling.models import CouplingModel
from dmp_obstacle_avoidance.coupling.safety import CouplingSafety
from dmp_obstacle_avoidance.dmp import DMP


@config_dataclass(CONTROLLER, group="coupling")
class CouplingParameters:
    """The ``coupling`` entries of the controller's parameter table (``control.config``); the
    hand-tuned eq. 5.1b gains there are for 2 s movements: C_t acts as C_t / tau^2 on the
    acceleration, so slower movements need larger gains for the same detour."""

    @classmethod
    def from_mapping(cls, values) -> "CouplingParameters":
        """From a node's parameter values (or any mapping holding these names)."""
        return cls(**{name: values[name] for name in cls.__dataclass_fields__ if name in values})

    def safety(self) -> CouplingSafety:
        return CouplingSafety(max_norm=self.coupling_max, project_orthogonal=self.project_orthogonal)

    def hand_tuned(self) -> CouplingModel:
        return CouplingModel.hand_tuned(gamma=tuple(self.gamma), k=self.k, beta=self.beta, safety=self.safety())


class CouplingChoice(NamedTuple):
    dmp: Optional[DMP]         # the model's DMP; None = the controller's default
    coupling: object           # what ReactiveController(coupling=...) takes
    description: str           # for logs and reports
    warnings: List[str]


def build_coupling(params: Optional[CouplingParameters] = None, fall_back: bool = False) -> CouplingChoice:
    """The controller's coupling term.

    An explicit ``model_file`` must load (``ModelFileError`` otherwise; with
    ``fall_back``, a file that exists but is refused -- the other family than
    ``model_family``, missing arrays, corrupt -- gives the hand-tuned term and a
    warning that says why, as a running node wants it). With
    ``use_learnt_model`` and no file, the default model is used if it exists;
    a missing default falls back to the hand-tuned term with a warning.
    ``untrained_shapes: hand_tuned`` routes obstacles of shapes the model was
    not trained on to the hand-tuned term."""
    p = params or CouplingParameters()
    hand = p.hand_tuned()
    warnings = []
    use_default = p.use_learnt_model
    if use_default and not p.model_file and not default_model_path().is_file():
        warnings.append(f"no default model at {default_model_path()} (make model); hand-tuned coupling")
        use_default = False
    fallback = hand if p.untrained_shapes == "hand_tuned" else None
    try:
        dmp, coupling, description = load_model(p.model_file, use_default, p.safety(), fallback, p.model_family)
    except ModelFileError as exc:
        missing = p.model_file and not Path(p.model_file).is_file()
        if not fall_back or missing:
            raise
        warnings.append(f"model refused: {exc}; hand-tuned coupling")
        return CouplingChoice(None, hand, f"hand-tuned gamma={list(p.gamma)} (model refused: {exc})", warnings)
    if coupling is None:
        coupling, description = hand, f"hand-tuned gamma={list(p.gamma)}"
    return CouplingChoice(dmp, coupling, description, warnings)
