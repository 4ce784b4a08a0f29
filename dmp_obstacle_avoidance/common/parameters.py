"""Declarative parameters: one entry per parameter (name, type, default, range,
unit, description, live or restart-only), from which everything else is made.

As moveit_servo generates its parameter struct from one declarative file, a
table of ``Parameter`` entries is the single source of a node's parameters:

* ``config_dataclass`` turns a table's entries of one ``group`` into the fields
  of a core config dataclass (``control.config.ControllerConfig``), and
  ``check_fields`` gives that config the table's per-field rules;
* ``ros.params`` declares the ROS parameters (descriptors with the ranges);
* ``markdown`` writes ``docs/parameters.md`` and ``yaml_text`` the shipped
  ``config/<node>.yaml`` (tests hold both equal to the tables).

Plain Python: no rclpy, no numpy.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Sequence, Tuple


@dataclass(frozen=True)
class Parameter:
    name: str
    default: Any
    description: str
    unit: str = ""
    range: Optional[Tuple[float, float]] = None   # numbers, or every element of a list
    choices: Optional[Sequence[str]] = None       # strings
    length: Optional[int] = None                  # lists
    live: bool = False                            # takes effect when set at run time
    read_only: bool = False
    group: str = "node"                           # which object it configures (``config_dataclass``)

    @property
    def type_name(self) -> str:
        if isinstance(self.default, bool):
            return "bool"
        if isinstance(self.default, list):
            return f"double[{self.length}]" if self.length else "double[]"
        return type(self.default).__name__.replace("str", "string").replace("float", "double")

    @property
    def python_type(self) -> type:
        return type(self.default)

    def coerce(self, value):
        """``value`` in the entry's own type where that loses nothing (an int for a double,
        a numpy scalar or array, a tuple for a list); anything else is returned as it is,
        for ``check`` to refuse."""
        if isinstance(self.default, bool):
            return bool(value) if type(value).__name__ in ("bool", "bool_") else value
        if isinstance(self.default, list):
            if isinstance(value, str):
                return value  # iterable, but not a list of numbers
            try:
                return [float(v) for v in (value.reshape(-1) if hasattr(value, "reshape") else value)]
            except (TypeError, ValueError):
                return value
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return value
        if isinstance(self.default, float):
            return float(value)
        if isinstance(self.default, int) and float(value).is_integer():
            return int(value)
        return value

    def check(self, value) -> Optional[str]:
        """A reason ``value`` is refused, or ``None``."""
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else f"{self.name} must be true or false, got {value!r}"
        if isinstance(self.default, list):
            try:
                if isinstance(value, str):
                    raise TypeError(value)
                values = [float(v) for v in value]
            except (TypeError, ValueError):
                return f"{self.name} must be a list of numbers, got {value!r}"
            if self.length is not None and len(values) != self.length:
                return f"{self.name} must have {self.length} elements, got {len(values)}"
            if not all(math.isfinite(v) for v in values):
                return f"{self.name} must be finite, got {list(value)}"
            if self.range is not None and any(not (self.range[0] <= v <= self.range[1]) for v in values):
                return f"{self.name} elements must be in [{self.range[0]}, {self.range[1]}], got {list(value)}"
            return None
        if isinstance(self.default, str):
            if not isinstance(value, str):
                return f"{self.name} must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"{self.name} must be one of {list(self.choices)}, got {value!r}"
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{self.name} must be a number, got {value!r}"
        if isinstance(self.default, int) and not isinstance(value, int):
            return f"{self.name} must be an integer, got {value!r}"
        if not math.isfinite(float(value)):
            return f"{self.name} must be finite, got {value!r}"
        if self.range is not None and not (self.range[0] <= value <= self.range[1]):
            return f"{self.name} must be in [{self.range[0]}, {self.range[1]}], got {value!r}"
        return None


def parameter_table(*parameters: Parameter) -> Dict[str, Parameter]:
    """The entries by name, in the order given (the docs' and the YAML's order)."""
    table = {p.name: p for p in parameters}
    if len(table) != len(parameters):
        raise ValueError("a parameter is declared twice")
    return table


def defaults(table: Dict[str, Parameter], group: Optional[str] = None) -> dict:
    """``{name: default}`` of the table (of one group)."""
    return {name: (list(p.default) if isinstance(p.default, list) else p.default) for name, p in table.items()
            if group is None or p.group == group}


def config_dataclass(table: Dict[str, Parameter], group: str):
    """Class decorator: a dataclass whose fields are the table's entries of ``group``, with
    their defaults, in table order (the class adds methods, not fields)."""
    entries = [p for p in table.values() if p.group == group]

    def build(cls):
        annotations = {}
        for p in entries:
            annotations[p.name] = p.python_type.__name__
            if isinstance(p.default, list):
                setattr(cls, p.name, field(default_factory=lambda value=tuple(p.default): list(value)))
            else:
                setattr(cls, p.name, p.default)
        cls.__annotations__ = annotations
        cls.PARAMETERS = {p.name: p for p in entries}
        return dataclass(cls)
    return build


def check_fields(config, parameters: Dict[str, Parameter]):
    """Coerce every field of ``config`` named in ``parameters`` to its entry's type and apply
    the entry's rule; ``ValueError`` with the first reason."""
    for name, p in parameters.items():
        value = p.coerce(getattr(config, name))
        reason = p.check(value)
        if reason:
            raise ValueError(reason)
        setattr(config, name, value)
    return config


def _span(p: Parameter) -> str:
    return f"[{p.range[0]:g}, {p.range[1]:g}]" if p.range else (" \\| ".join(p.choices) if p.choices else "")


def markdown(node: str, table: Dict[str, Parameter]) -> str:
    """One node's table as Markdown (docs/parameters.md)."""
    rows = [f"### `{node}`", "", "| name | type | default | range | unit | live | description |",
            "|---|---|---|---|---|---|---|"]
    for p in table.values():
        default = p.default if not isinstance(p.default, float) else f"{p.default:.6g}"
        live = "read-only" if p.read_only else ("yes" if p.live else "restart")
        text = p.description.replace("|", "\\|")
        rows.append(f"| `{p.name}` | {p.type_name} | `{default}` | {_span(p)} | {p.unit} | {live} | {text} |")
    return "\n".join(rows) + "\n"


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"' if value == "" or not value.replace("_", "").isalnum() else value
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    text = repr(value)
    if isinstance(value, float) and "e" in text and "." not in text:
        text = text.replace("e", ".0e")  # YAML 1.1 reads 1e-06 as a string, 1.0e-06 as a float
    return text


def yaml_text(node: str, table: Dict[str, Parameter], executable: Optional[str] = None) -> str:
    """The node's ROS parameter file with every default, a comment per entry
    (unit, range or choices, restart-only); the descriptions are in docs/parameters.md."""
    lines = [f"# {node} parameters, generated from the node's parameter table by "
             f"`dmp-oa params {node} --yaml` (descriptions: docs/parameters.md)",
             f"# ros2 run dmp_obstacle_avoidance {executable or node} --ros-args --params-file <this file>",
             f"{node}:", "  ros__parameters:"]
    for p in table.values():
        entry = f"    {p.name}: {_yaml_value(p.default)}"
        notes = [n for n in (p.unit, _span(p).replace("\\|", "|"),
                             "read-only" if p.read_only else ("live" if p.live else "restart-only")) if n]
        # at least one space before the comment: YAML reads "value# note" as one string
        lines.append(f"{entry + ' ':<44}# {', '.join(notes)}" if notes else entry)
    return "\n".join(lines) + "\n"


#: Entries every node with a fixed-rate loop has.
CPU_NICE = Parameter("cpu_nice", -10, "process niceness requested at start-up: a control loop must not share the "
                     "CPU equally with batch work (as ros2_control raises its loop's priority); needs root or "
                     "CAP_SYS_NICE, else a warning and the inherited priority", "", (-20, 19))
FRAME_ID = Parameter("frame_id", "world", "frame of every message", read_only=True)
