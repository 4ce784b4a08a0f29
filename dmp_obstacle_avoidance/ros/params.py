"""Declaring node parameters with descriptors and ranges, and refusing bad ones.

``declare_parameter`` itself raises for a YAML value out of range or of the
wrong type (DESIGN.md section 6); this turns that into a ``ConfigError`` with
the reason, warns about keys in the file that no parameter has, and checks
array lengths and custom rules on every later change as well.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult


class ConfigError(Exception):
    """A parameter problem that should stop the node with a clear reason."""


@dataclass
class Param:
    default: Any
    description: str
    range: Optional[Sequence[float]] = None  # (lo, hi) for numbers
    length: Optional[int] = None             # for arrays
    choices: Optional[Sequence[str]] = None  # for strings
    read_only: bool = False


def _descriptor(name: str, p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=p.description, read_only=p.read_only)
    if p.range is not None and isinstance(p.default, bool) is False:
        if isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.range[0]), to_value=float(p.range[1]))]
        elif isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(p.range[0]), to_value=int(p.range[1]), step=1)]
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    return d


def check_value(name: str, p: Param, value) -> Optional[str]:
    """A reason the value is refused, or None (range checks beyond rcl's own)."""
    if p.length is not None and len(value) != p.length:
        return f"{name} must have {p.length} elements, got {len(value)}"
    if p.choices and value not in p.choices:
        return f"{name} must be one of {list(p.choices)}, got {value!r}"
    if p.range is not None and isinstance(p.default, list):
        lo, hi = p.range
        if any(not (lo <= v <= hi) for v in value):
            return f"{name} elements must be in [{lo}, {hi}], got {list(value)}"
    return None


def declare_all(node, spec: Dict[str, Param], extra_check: Callable[[dict], Optional[str]] = None) -> dict:
    """Declare every parameter of ``spec``; return their values by name.

    Raises ``ConfigError`` on any refused value; registers a callback so later
    changes pass the same checks (and ``extra_check`` on the merged values)."""
    def on_set(params):
        values = {n: node.get_parameter(n).value for n in spec if node.has_parameter(n)}
        for prm in params:
            if prm.name in spec:
                reason = check_value(prm.name, spec[prm.name], prm.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
                values[prm.name] = prm.value
        if extra_check is not None and len(values) == len(spec):
            reason = extra_check(values)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)  # before declaring: YAML values are checked too
    values = {}
    for name, p in spec.items():
        try:
            values[name] = node.declare_parameter(name, p.default, _descriptor(name, p)).value
        except Exception as exc:  # rclpy raises several exception types here
            raise ConfigError(f"parameter {name!r}: {exc}") from None
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(set(overrides) - set(spec) - {"use_sim_time"})
    if unknown:
        node.get_logger().warn(f"unknown parameters ignored (misspelt?): {', '.join(unknown)}")
    if extra_check is not None:
        reason = extra_check(values)
        if reason:
            raise ConfigError(reason)
    return values
