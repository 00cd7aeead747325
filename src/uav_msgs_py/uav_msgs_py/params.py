"""Parameter specifications, ROS-free: what a node declares, how a config travels as ``-p``.

A :class:`ParamSpec` names one ROS parameter: its type, default, description, unit, real range
(inclusive) and whether it may change while the node runs.  Packages build their specs from
dataclass field metadata (:func:`ros_param` in ``dataclasses.field(metadata=...)``, read by
:func:`specs_from_dataclass`), so the configuration dataclass, the declared parameters, the
scenario's ``--ros-args -p`` mapping (:func:`values_from_config`, :func:`ros_args`) and the
README's parameter table (:func:`render_table`) come from one declaration.

An *optional* field (``None`` means off or unknown) travels as :data:`OFF` (any negative value
reads back as ``None``); its ROS range therefore starts at :data:`OFF`.

:mod:`uav_msgs_py.node_support` turns specs into ``ParameterDescriptor`` s and reads them back.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from uav_msgs_py.topics import DEFAULT_UAV

#: A parameter value as rcl types it.
ParamValue = bool | int | float | str | list[float] | list[str]

#: Lockstep or real time (DESIGN.md, "Stepping").
MODES = ("lockstep", "realtime")

#: The value an optional parameter takes for ``None`` (off / unknown).
OFF = -1.0

#: Parameter types (rcl's names, without the ``PARAMETER_`` prefix).
KINDS = ("bool", "integer", "double", "string", "double_array")

_META_KEY = "ros"


class ParameterError(ValueError):
    """A declared parameter has a value the node cannot use; the message names it."""


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Attributes:
        name: the ROS name (``ekf.q_velocity``).
        kind: one of :data:`KINDS`.
        default: the default, as the config holds it (``None`` for an optional one that is off).
        description: what it is (one phrase, no unit, no range: those have their fields).
        unit: the unit (``m``, ``rad``, ``(m/s)^2/s``; empty for none).
        lo: inclusive lower bound of a number (of each element of an array).
        hi: inclusive upper bound.
        read_only: False when the node applies a change while it runs.
        length: the number of elements of a ``double_array``.
        choices: the values a ``string`` may take (empty: any).
        optional: ``None`` in the config travels as :data:`OFF`.
        attr: the config dataclass field it fills (empty: not a config field).
    """

    name: str
    kind: str
    default: Any
    description: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    read_only: bool = True
    length: int | None = None
    choices: tuple[str, ...] = ()
    optional: bool = False
    attr: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name!r}: kind {self.kind!r} is not one of {KINDS}")
        numeric = self.kind in ("integer", "double", "double_array")
        if numeric and (self.lo is None or self.hi is None or not self.lo <= self.hi
                        or not (math.isfinite(self.lo) and math.isfinite(self.hi))):
            raise ValueError(f"parameter {self.name!r}: a number needs a finite range lo <= hi")
        if self.kind == "double_array" and not self.length:
            raise ValueError(f"parameter {self.name!r}: an array needs its length")
        if self.optional and (self.kind != "double" or self.lo is None or self.lo < 0.0):
            raise ValueError(f"parameter {self.name!r}: only a double with lo >= 0 can be optional")
        self.from_ros(self.to_ros(self.default))  # the default must itself be valid

    @property
    def ros_lo(self) -> float | None:
        """The lower bound of the ROS range (:data:`OFF` for an optional one)."""
        return OFF if self.optional else self.lo

    def to_ros(self, value: Any) -> ParamValue:
        """A config value as the parameter carries it (``None`` -> :data:`OFF`, tuple -> list)."""
        if self.kind == "double":
            return OFF if value is None and self.optional else float(value)
        if self.kind == "integer":
            return int(value)
        if self.kind == "bool":
            return bool(value)
        if self.kind == "string":
            return str(value)
        return [float(v) for v in value]

    def from_ros(self, value: Any) -> Any:
        """A parameter value as the config holds it, checked against the spec.

        Raises:
            ParameterError: naming the parameter, for a value outside its range, not one of its
                choices or of the wrong length.
        """
        if self.kind == "double":
            v = float(value)
            if self.optional and v < 0.0:
                return None
            self._check_number(v)
            return v
        if self.kind == "integer":
            v_int = int(value)
            self._check_number(v_int)
            return v_int
        if self.kind == "bool":
            return bool(value)
        if self.kind == "string":
            s = str(value)
            if self.choices and s not in self.choices:
                raise ParameterError(f"parameter {self.name!r}: {s!r} is not one of {', '.join(self.choices)}")
            return s
        out = tuple(float(v) for v in value)
        if len(out) != self.length:
            raise ParameterError(f"parameter {self.name!r}: expected {self.length} values, got {list(out)}")
        for v in out:
            self._check_number(v, whole=list(out))
        return out

    def _check_number(self, v: float, whole: Any = None) -> None:
        assert self.lo is not None and self.hi is not None
        if not (math.isfinite(v) and self.lo <= v <= self.hi):
            got = v if whole is None else whole
            raise ParameterError(f"parameter {self.name!r}: {got!r} is not a finite number in {self.range_text}")

    @property
    def range_text(self) -> str:
        """The range as the README and the descriptor say it (empty for none)."""
        if self.kind in ("integer", "double", "double_array"):
            text = f"[{_num(self.lo)}, {_num(self.hi)}]"
            if self.kind == "double_array":
                text = f"{self.length} values in {text}"
            return text + (f", or {OFF:g}: off" if self.optional else "")
        if self.choices:
            return "one of: " + ", ".join(self.choices)
        return ""

    @property
    def full_description(self) -> str:
        """The descriptor's text: description, unit, range, settable or not."""
        unit = f", {self.unit}" if self.unit else ""
        rng = f" {self.range_text}" if self.range_text else ""
        return f"{self.description}{unit}{rng}" + ("" if self.read_only else " (settable at run time)")


def _num(x: float | None) -> str:
    """A bound as the table prints it: whole numbers in full, others by ``:g``."""
    assert x is not None
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e12 else f"{x:g}"


def ros_param(name: str, description: str, unit: str = "", lo: float | None = None, hi: float | None = None,
              *, read_only: bool = True, optional: bool = False, length: int | None = None,
              choices: Sequence[str] = ()) -> dict[str, Any]:
    """Field metadata that makes a dataclass field a ROS parameter (see :func:`specs_from_dataclass`).

    Args:
        name: the ROS name without the group prefix.
        description: what the field is.
        unit: its unit.
        lo: inclusive lower bound (numbers).
        hi: inclusive upper bound (numbers).
        read_only: False when a running node applies a change.
        optional: ``None`` travels as :data:`OFF`.
        length: the length of a tuple of floats.
        choices: the values a string may take.

    Returns:
        ``{"ros": {...}}`` for ``dataclasses.field(metadata=...)``.
    """
    return {_META_KEY: {"name": name, "description": description, "unit": unit, "lo": lo, "hi": hi,
                        "read_only": read_only, "optional": optional, "length": length,
                        "choices": tuple(choices)}}


def _kind_of(value: Any, optional: bool) -> str:
    if value is None and optional:
        return "double"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (tuple, list)):
        return "double_array"
    raise TypeError(f"no parameter type for {value!r}")


def specs_from_dataclass(defaults: Any, prefix: str = "", skip: Iterable[str] = ()) -> tuple[ParamSpec, ...]:
    """The specs of a config dataclass, in field order, from its :func:`ros_param` metadata.

    Args:
        defaults: an instance of the dataclass whose values are the parameters' defaults (the
            type of each parameter follows its default).
        prefix: prepended to each ROS name (``"ekf."``).
        skip: fields that are not parameters (nested configs the caller declares itself).

    Returns:
        One spec per field, ``attr`` set to the field's name.

    Raises:
        TypeError: for a field that has no :func:`ros_param` metadata and is not skipped.
    """
    skipped = set(skip)
    out = []
    for f in dataclasses.fields(defaults):
        if f.name in skipped:
            continue
        meta = f.metadata.get(_META_KEY)
        if meta is None:
            raise TypeError(f"{type(defaults).__name__}.{f.name} has no ROS parameter metadata "
                            "(add dataclasses.field(metadata=ros_param(...)))")
        value = getattr(defaults, f.name)
        out.append(ParamSpec(name=prefix + meta["name"], kind=_kind_of(value, meta["optional"]),
                             default=value, attr=f.name,
                             **{k: v for k, v in meta.items() if k != "name"}))
    return tuple(out)


def values_from_config(specs: Iterable[ParamSpec], config: Any) -> dict[str, ParamValue]:
    """``{ros name: value}`` of a config's fields (what a launcher passes with ``-p``)."""
    return {s.name: s.to_ros(getattr(config, s.attr)) for s in specs if s.attr}


def config_kwargs(specs: Iterable[ParamSpec], values: Mapping[str, Any]) -> dict[str, Any]:
    """``{field: value}`` from read-back values keyed by ROS name (as :func:`read_values` gives)."""
    return {s.attr: values[s.name] for s in specs if s.attr}


def read_values(specs: Iterable[ParamSpec], raw: Mapping[str, Any]) -> dict[str, Any]:
    """Parameter values (``{ros name: value}``, absent ones take the default) as the config holds
    them, checked.

    Raises:
        ParameterError: for a value the spec refuses.
    """
    return {s.name: s.from_ros(raw[s.name]) if s.name in raw else s.default for s in specs}


# ============================================================================================
# The command line: -p name:=value
# ============================================================================================


def format_value(v: ParamValue | Sequence[float] | Sequence[str]) -> str:
    """A value as ``-p name:=VALUE`` must spell it so that rcl parses the intended type:
    floats always with a ``.`` or exponent and 17 significant digits (round trip exact).

    Raises:
        ValueError: for a float that is not finite.
    """
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"parameter value {v!r} is not finite")
        r = repr(v)
        if "." not in r and "e" not in r and "inf" not in r:
            r += ".0"
        elif "e" in r and "." not in r.split("e")[0]:
            mant, exp = r.split("e")
            r = f"{mant}.0e{exp}"
        return r
    if isinstance(v, str):
        return _quote(v)
    items: list[Any] = list(v)
    if items and all(isinstance(x, str) for x in items):
        return "[" + ",".join(_quote(str(x), always=True) for x in items) + "]"
    return "[" + ",".join(format_value(float(x)) for x in items) + "]"


def _quote(v: str, always: bool = False) -> str:
    """A YAML single-quoted scalar unless the bare text already reads back as this string."""
    if not always:
        try:
            if yaml.safe_load(v) == v and v.strip() == v and "," not in v:
                return v
        except yaml.YAMLError:
            pass
    return "'" + v.replace("'", "''") + "'"


def ros_args(params: Mapping[str, Any]) -> list[str]:
    """``['-p', 'name:=value', ...]`` for ``--ros-args`` (values by :func:`format_value`)."""
    out: list[str] = []
    for name, value in params.items():
        out += ["-p", f"{name}:={format_value(value)}"]
    return out


# ============================================================================================
# The README table
# ============================================================================================


def _default_text(spec: ParamSpec) -> str:
    v = spec.to_ros(spec.default)
    if spec.optional and spec.default is None:
        return f"{OFF:g} (off)"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
    return f"`{v}`" if isinstance(v, str) and v else ("(empty)" if v == "" else str(v))


def render_table(nodes: Mapping[str, Sequence[ParamSpec]]) -> str:
    """The markdown parameter table: node, name, type, default, range, unit, settable, description.

    A parameter that several nodes declare alike is one row naming them all (``all`` when every
    node has it); rows follow the order in which the nodes and their parameters are given.

    Args:
        nodes: each node's parameters, in the order the table lists them.

    Returns:
        The table, ending in a newline (deterministic: the same input gives the same text).
    """
    who: dict[ParamSpec, list[str]] = {}
    for node, specs in nodes.items():
        for s in specs:
            who.setdefault(s, []).append(node)
    rows = ["| node | name | type | default | range | unit | settable | description |",
            "|---|---|---|---|---|---|---|---|"]
    for s, declared_by in who.items():
        node_text = "all" if len(declared_by) == len(nodes) > 1 else ", ".join(declared_by)
        cells = [node_text, f"`{s.name}`", s.kind, _default_text(s), s.range_text, s.unit,
                 "no" if s.read_only else "yes", s.description]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


#: The parameters every node of the graph has (node_support.declare_common).
COMMON_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("uav", "string", DEFAULT_UAV, "UAV namespace token (topics /<uav>/...)"),
    ParamSpec("mode", "string", "lockstep", "stepping: lockstep (wait for replies) or realtime "
              "(wall-clock frames, latest commands)", choices=MODES),
    ParamSpec("startup_timeout_s", "double", 60.0, "wall-clock time to wait for matched endpoints "
              "at start-up", "s", 0.0, 3600.0),
    ParamSpec("wait_subscribers", "string", "", "start-up: comma-separated 'topic=count' pairs, the "
              "matched subscribers each publisher waits for before this node subscribes to its "
              "inputs (default: 1 per data publisher)"),
)

#: A node's place in a team (the nodes of a UAV in a graph of two or more: ``bringup.launch``).
TEAM_INDEX = ParamSpec("team.index", "integer", -1, "this UAV's team index in a graph of several UAVs "
                       "(-1: a one-UAV graph, no link)", "", -1, 1023)
TEAM_SIZE = ParamSpec("team.size", "integer", 1, "how many UAVs the team has (with team.index >= 0)", "", 1, 1024)
