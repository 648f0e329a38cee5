"""The contract between a CasADi plant model and the FMU builder (:mod:`uavform.plant.fmu_build`).

A model describes itself with a :class:`ModelSpec`: its FMI variables (inputs, outputs,
parameters, each a :class:`Variable`) and three CasADi Functions,

* ``init(p[n_p]) -> x0[n_x]``: the initial state from the parameters,
* ``step(x[n_x], u[n_u], p[n_p], dt[1]) -> (x_next[n_x], act[n_act])``: one step of length
  ``dt`` (s) and the actuator values applied during it,
* ``actuators(x, u, p) -> act[n_act]``: the actuator values the model would apply now,

where ``u`` is ordered as :attr:`ModelSpec.inputs`, ``p`` as :attr:`ModelSpec.parameters`,
and every output reads one entry of ``x`` (``source="state"``) or of ``act``
(``source="actuator"``). Units are SI strings in the Modelica/FMI syntax ("m", "m/s2",
"N.m", "kg.m2", "rad/s", "1" for dimensionless, "" for none).

Both dataclasses validate themselves on construction and raise :class:`ValueError` with a
message naming the offending variable or Function.

Value references, the FMI numbering of the variables (:func:`value_references`): outputs
``0 .. n_out-1`` in ``spec.outputs`` order, then inputs ``n_out .. n_out+n_u-1`` in
``spec.inputs`` order, then parameters in ``spec.parameters`` order.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import casadi

__all__ = ["ModelSpec", "Variable", "in_range", "range_text", "value_references"]

_C_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_SOURCES = ("state", "actuator")
_METADATA_FIELDS = ("author", "version", "license", "copyright")


def _optional_float(owner: str, field: str, value: float | None) -> float | None:
    """``value`` as a float (None stays None); rejects NaN and non-numbers."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{owner}: {field} must be a number or None, got {value!r}")
    value = float(value)
    if math.isnan(value):
        raise ValueError(f"{owner}: {field} is NaN")
    return value


def range_text(lo: float | None, hi: float | None, min_exclusive: bool = False) -> str:
    """An allowed range in words, e.g. ``"> 0"``, ``"in [0, 10]"``; ``""`` if unbounded."""
    if lo is not None and hi is not None:
        return f"in {'(' if min_exclusive else '['}{lo:g}, {hi:g}]"
    if lo is not None:
        return f"{'>' if min_exclusive else '>='} {lo:g}"
    if hi is not None:
        return f"<= {hi:g}"
    return ""


def in_range(value: float, lo: float | None, hi: float | None, min_exclusive: bool = False) -> bool:
    """True if ``value`` is finite and inside ``[lo, hi]`` (``(lo, hi]`` if ``min_exclusive``)."""
    if not math.isfinite(value):
        return False
    if lo is not None and (value <= lo if min_exclusive else value < lo):
        return False
    return hi is None or value <= hi


@dataclass(frozen=True)
class Variable:
    """One FMI variable of a model: an input, an output or a parameter.

    ``start`` is required for inputs and parameters; ``min``/``max`` give the allowed range
    (enforced by the FMU for parameters), ``min_exclusive`` makes ``min`` a strict bound
    (value must be > min). ``source`` and ``index`` are for outputs only: the output reads
    ``x[index]`` (``"state"``) or ``act[index]`` (``"actuator"``).
    """

    name: str
    description: str
    unit: str
    start: float | None = None
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    source: str = ""
    index: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"variable name must be a non-empty string, got {self.name!r}")
        owner = f"variable {self.name!r}"
        if self.name != self.name.strip() or any(ord(ch) < 32 for ch in self.name):
            raise ValueError(f"{owner}: name has leading/trailing blanks or control characters")
        if not isinstance(self.description, str):
            raise ValueError(f"{owner}: description must be a string")
        if not isinstance(self.unit, str) or any(ord(ch) < 32 or ch.isspace() for ch in self.unit):
            raise ValueError(f"{owner}: unit must be a string without blanks, got {self.unit!r}")
        for field in ("start", "min", "max"):
            object.__setattr__(self, field, _optional_float(owner, field, getattr(self, field)))
        if self.start is not None and not math.isfinite(self.start):
            raise ValueError(f"{owner}: start must be finite, got {self.start}")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"{owner}: min = {self.min} is greater than max = {self.max}")
        if not isinstance(self.min_exclusive, bool):
            raise ValueError(f"{owner}: min_exclusive must be a bool")
        if self.min_exclusive and self.min is None:
            raise ValueError(f"{owner}: min_exclusive=True needs a min")
        if self.source not in ("",) + _SOURCES:
            raise ValueError(f"{owner}: source must be 'state', 'actuator' or '', got {self.source!r}")
        if isinstance(self.index, bool) or not isinstance(self.index, int) or self.index < 0:
            raise ValueError(f"{owner}: index must be a non-negative integer, got {self.index!r}")

    def range_text(self) -> str:
        """The allowed range in words (:func:`range_text`)."""
        return range_text(self.min, self.max, self.min_exclusive)

    def in_range(self, value: float) -> bool:
        """True if ``value`` is finite and in the allowed range (:func:`in_range`)."""
        return in_range(value, self.min, self.max, self.min_exclusive)


def _numel_vector(fn: casadi.Function, kind: str, i: int) -> int:
    """Number of entries of input/output ``i`` of ``fn``, which must be a dense vector."""
    sp = fn.sparsity_in(i) if kind == "input" else fn.sparsity_out(i)
    rows, cols = sp.size1(), sp.size2()
    if min(rows, cols) > 1:
        raise ValueError(
            f"Function {fn.name()!r}: {kind} {i} must be a vector, got a {rows} x {cols} matrix"
        )
    if kind == "input" and not sp.is_dense():
        raise ValueError(f"Function {fn.name()!r}: input {i} must be dense")
    return rows * cols


@dataclass(frozen=True)
class ModelSpec:
    """Everything the FMU builder needs to know about a CasADi plant model.

    ``inner_step`` (s) is the fixed internal step the FMU takes; ``default_experiment`` is
    ``(startTime, stopTime, stepSize)`` in s. The sizes ``n_x``, ``n_u``, ``n_p``, ``n_act``
    are read from the Functions' sparsities and checked against the variable lists.
    ``ordered_pairs`` names parameter pairs ``(lower, upper)`` that must satisfy
    ``lower <= upper`` (a saturation's limits, say): the FMU refuses to initialize otherwise.
    The C layer stays model-independent; it reads the pairs from the generated configuration.
    ``author``, ``version``, ``license`` and ``copyright`` describe the model in
    modelDescription.xml (each written only when not empty).
    """

    model_identifier: str
    model_name: str
    description: str
    inner_step: float
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    parameters: tuple[Variable, ...]
    init: casadi.Function
    step: casadi.Function
    actuators: casadi.Function
    default_experiment: tuple[float, float, float]
    ordered_pairs: tuple[tuple[str, str], ...] = ()
    author: str = ""
    version: str = ""
    license: str = ""
    copyright: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.model_identifier, str) or not _C_IDENTIFIER.match(self.model_identifier):
            raise ValueError(
                f"model_identifier must be a C identifier ([A-Za-z_][A-Za-z0-9_]*), "
                f"got {self.model_identifier!r}"
            )
        if not isinstance(self.model_name, str) or not self.model_name:
            raise ValueError("model_name must be a non-empty string")
        if isinstance(self.inner_step, bool) or not isinstance(self.inner_step, (int, float)) \
                or not math.isfinite(self.inner_step) or self.inner_step <= 0:
            raise ValueError(f"inner_step must be a positive number of seconds, got {self.inner_step!r}")
        object.__setattr__(self, "inner_step", float(self.inner_step))
        for group in ("inputs", "outputs", "parameters"):
            values = tuple(getattr(self, group))
            if not all(isinstance(v, Variable) for v in values):
                raise ValueError(f"{group} must hold Variable objects")
            object.__setattr__(self, group, values)
        for field in _METADATA_FIELDS:
            value = getattr(self, field)
            if not isinstance(value, str) or any(ord(ch) < 32 for ch in value):
                raise ValueError(f"{field} must be a string without control characters, got {value!r}")
        self._check_functions()
        self._check_variables()
        self._check_experiment()
        self._check_ordered_pairs()

    # --- sizes -----------------------------------------------------------------------------

    @property
    def n_x(self) -> int:
        """Number of states (entries of ``x``)."""
        return _numel_vector(self.init, "output", 0)

    @property
    def n_u(self) -> int:
        """Number of inputs (entries of ``u``)."""
        return _numel_vector(self.step, "input", 1)

    @property
    def n_p(self) -> int:
        """Number of parameters (entries of ``p``)."""
        return _numel_vector(self.init, "input", 0)

    @property
    def n_act(self) -> int:
        """Number of actuator values (entries of ``act``)."""
        return _numel_vector(self.step, "output", 1)

    # --- validation ------------------------------------------------------------------------

    def _check_functions(self) -> None:
        for attr, n_in, n_out in (("init", 1, 1), ("step", 4, 2), ("actuators", 3, 1)):
            fn = getattr(self, attr)
            if not isinstance(fn, casadi.Function):
                raise ValueError(f"{attr} must be a casadi.Function, got {type(fn).__name__}")
            if fn.n_in() != n_in or fn.n_out() != n_out:
                raise ValueError(
                    f"{attr} Function {fn.name()!r} must have {n_in} inputs and {n_out} outputs, "
                    f"has {fn.n_in()} and {fn.n_out()}"
                )
        n_x, n_u, n_p, n_act = self.n_x, self.n_u, self.n_p, self.n_act
        expected = {
            "step": ([n_x, n_u, n_p, 1], [n_x, n_act]),
            "actuators": ([n_x, n_u, n_p], [n_act]),
        }
        labels = {"step": (["x", "u", "p", "dt"], ["x_next", "act"]),
                  "actuators": (["x", "u", "p"], ["act"])}
        for attr, (ins, outs) in expected.items():
            fn = getattr(self, attr)
            for kind, sizes, names in (("input", ins, labels[attr][0]), ("output", outs, labels[attr][1])):
                for i, (n, label) in enumerate(zip(sizes, names)):
                    got = _numel_vector(fn, kind, i)
                    if got != n:
                        raise ValueError(
                            f"{attr} Function {fn.name()!r}: {kind} {i} ({label}) has {got} entries, "
                            f"expected {n} (n_x={n_x}, n_u={n_u}, n_p={n_p}, n_act={n_act})"
                        )
        if n_x < 1:
            raise ValueError("the model must have at least one state")

    def _check_variables(self) -> None:
        if len(self.inputs) != self.n_u:
            raise ValueError(
                f"{len(self.inputs)} inputs declared but the step Function takes n_u = {self.n_u}"
            )
        if len(self.parameters) != self.n_p:
            raise ValueError(
                f"{len(self.parameters)} parameters declared but the init Function takes n_p = {self.n_p}"
            )
        seen: set[str] = set()
        for v in self.inputs + self.outputs + self.parameters:
            if v.name in seen:
                raise ValueError(f"variable name {v.name!r} is used more than once")
            seen.add(v.name)
        for group, values in (("input", self.inputs), ("parameter", self.parameters)):
            for v in values:
                if v.source:
                    raise ValueError(f"{group} {v.name!r}: source is for outputs only")
                if v.start is None:
                    raise ValueError(f"{group} {v.name!r} needs a start value")
                if not v.in_range(v.start):
                    raise ValueError(
                        f"{group} {v.name!r}: start = {v.start:g} is out of range: must be {v.range_text()}"
                    )
        for v in self.outputs:
            if v.source not in _SOURCES:
                raise ValueError(f"output {v.name!r}: source must be 'state' or 'actuator', got {v.source!r}")
            size = self.n_x if v.source == "state" else self.n_act
            if v.index >= size:
                raise ValueError(
                    f"output {v.name!r}: index {v.index} is out of range for source {v.source!r} "
                    f"(size {size})"
                )
            if v.start is not None:
                raise ValueError(f"output {v.name!r}: outputs are calculated and take no start value")

    def _check_ordered_pairs(self) -> None:
        try:
            pairs = tuple((lower, upper) for lower, upper in self.ordered_pairs)
        except (TypeError, ValueError):
            raise ValueError(f"ordered_pairs must be (lower, upper) pairs of parameter names, "
                             f"got {self.ordered_pairs!r}") from None
        names = {v.name for v in self.parameters}
        for pair in pairs:
            for name in pair:
                if name not in names:
                    raise ValueError(f"ordered pair {pair!r}: {name!r} is not a parameter")
            if pair[0] == pair[1]:
                raise ValueError(f"ordered pair {pair!r} names {pair[0]!r} twice")
        object.__setattr__(self, "ordered_pairs", pairs)

    def _check_experiment(self) -> None:
        try:
            start, stop, step = (float(t) for t in self.default_experiment)
        except (TypeError, ValueError):
            raise ValueError(
                f"default_experiment must be (startTime, stopTime, stepSize), got {self.default_experiment!r}"
            ) from None
        if not all(math.isfinite(t) for t in (start, stop, step)) or stop <= start or step <= 0:
            raise ValueError(
                f"default_experiment needs finite startTime < stopTime and stepSize > 0, "
                f"got {self.default_experiment!r}"
            )
        object.__setattr__(self, "default_experiment", (start, stop, step))


def value_references(spec: ModelSpec) -> dict[str, int]:
    """FMI value reference of every variable by name: outputs, then inputs, then parameters."""
    ordered = spec.outputs + spec.inputs + spec.parameters
    return {v.name: vr for vr, v in enumerate(ordered)}
