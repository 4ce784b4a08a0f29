"""Declaring a node's parameters from its table (``parameter_tables.py``) and
checking every change.

``declare_parameter`` itself raises for a YAML value out of range or of the
wrong type (DESIGN.md section 6); this turns that into a ``ConfigError`` with
the reason, warns about keys in the file that no parameter has, checks every
later change with the table's rules and the node's own ``extra_check``, and
refuses a change of a restart-only parameter with that reason instead of
answering ``successful=True`` and doing nothing. Live changes go to the node's
``on_live(changed, values)``, which applies them (or returns a reason).
"""
from __future__ import annotations

from typing import Callable, Dict, Optional

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter as RclpyParameter

from dmp_obstacle_avoidance.common.parameters import Parameter


class ConfigError(Exception):
    """A parameter problem that should stop the node with a clear reason."""


def _descriptor(p: Parameter) -> ParameterDescriptor:
    live = "read-only" if p.read_only else ("live" if p.live else "restart-only")
    unit = f" [{p.unit}]" if p.unit else ""
    d = ParameterDescriptor(name=p.name, description=f"{p.description}{unit} ({live})", read_only=p.read_only)
    if p.range is not None and not isinstance(p.default, (bool, list)):
        if isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.range[0]), to_value=float(p.range[1]))]
        elif isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(p.range[0]), to_value=int(p.range[1]), step=1)]
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    elif p.range is not None and isinstance(p.default, list):
        d.additional_constraints = f"{p.length} elements in [{p.range[0]}, {p.range[1]}]"
    return d


def _plain(p: Parameter, value):
    """rclpy gives double arrays as array.array; compare and store them as lists. An empty list
    reads as unset (``None``: rclpy's YAML parser has no empty arrays)."""
    if isinstance(p.default, list):
        return [] if value is None else [float(v) for v in value]
    return value


def _declared_default(p: Parameter):
    """What ``declare_parameter`` gets: the default, or for an empty list its type alone (rclpy
    would take ``[]`` for a byte array)."""
    return RclpyParameter.Type.DOUBLE_ARRAY if isinstance(p.default, list) and not p.default else p.default


def declare_all(node, table: Dict[str, Parameter], extra_check: Callable[[dict], Optional[str]] = None,
                on_live: Callable[[dict, dict], Optional[str]] = None) -> dict:
    """Declare every parameter of ``table``; return their values by name.

    Raises ``ConfigError`` on any refused value. Afterwards the values dict
    is kept current: a refused change leaves it (and the node) as it was."""
    values: dict = {}
    started = []  # empty while declaring: YAML overrides are checked, not applied

    def on_set(params):
        changed = {}
        for prm in params:
            p = table.get(prm.name)
            if p is None:
                continue
            given = [] if isinstance(p.default, list) and prm.value is None else prm.value
            reason = p.check(given)
            value = _plain(p, given) if reason is None else None
            if reason is None and started:
                if p.read_only:
                    reason = f"{p.name} is read-only"
                elif not p.live and value != values.get(p.name):
                    reason = (f"{p.name} is restart-only: it takes effect when the node starts "
                              f"(set it in the params file and restart)")
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changed[p.name] = value
        if not started:
            return SetParametersResult(successful=True)
        merged = {**values, **changed}
        reason = extra_check(merged) if extra_check is not None else None
        if reason is None and on_live is not None and changed:
            reason = on_live(changed, merged)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        values.update(changed)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)  # before declaring: YAML values are checked too
    for name, p in table.items():
        try:
            values[name] = _plain(p, node.declare_parameter(name, _declared_default(p), _descriptor(p)).value)
        except Exception as exc:  # rclpy raises several exception types here
            raise ConfigError(f"parameter {name!r}: {exc}") from None
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(set(overrides) - set(table) - {"use_sim_time"})
    if unknown:
        node.get_logger().warn(f"unknown parameters ignored (misspelt?): {', '.join(unknown)}")
    if extra_check is not None:
        reason = extra_check(values)
        if reason:
            raise ConfigError(reason)
    started.append(True)
    return values
