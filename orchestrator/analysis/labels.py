"""Words and units for figures and tables, from the homes of the names: a sweep metric by
:data:`~uavform.orchestrator.sweeps.rows.METRIC_LABELS`, a scenario key by its
:data:`~uavform.orchestrator.scenario.schema.SCHEMA` entry (``label`` and ``unit``): ``axis_label
("comms.default.delay")`` is ``"communication delay [s]"``; a name known to neither is shown as
itself. And the names of runs side by side (``uavform compare``): the values of the scenario keys
in which they differ, ``"delay=0.1 s, loss=0.3"`` (:func:`run_labels`).
"""

from __future__ import annotations

import numbers
import re
from collections.abc import Mapping, Sequence
from typing import Any

from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.scenario.schema import key_spec
from uavform.orchestrator.sweeps.rows import METRIC_LABELS

__all__ = ["AGGREGATE_LABELS", "MAX_LABEL_CHARS", "axis_label", "checked_labels", "quantity", "run_labels", "short_keys",
           "unit_text", "value_text", "words"]

#: Columns of ``sweep_metrics`` that are not a run's metric, in words and unit.
AGGREGATE_LABELS: dict[str, tuple[str, str]] = {
    "non_convergence_rate": ("fraction of runs not converged", ""),
}

#: Units of the schema that are no unit: a probability, a fraction, a count, a pure number.
DIMENSIONLESS = frozenset({"", "-", "1", "probability", "fraction", "count"})

#: At most this many differing keys name a run in :func:`run_labels` (then "...").
MAX_LABEL_KEYS = 3
#: A value in a run's label is cut to this many characters.
MAX_VALUE_CHARS = 16
#: The longest label a run may be given (``compare --labels``).
MAX_LABEL_CHARS = 80

_POWER = re.compile(r"(?<=[A-Za-z])\^?([23])(?![0-9])")


def unit_text(unit: str) -> str:
    """A unit as an axis shows it: ``m/s^2`` and ``m/s2`` as ``m/s²``, the frame after a comma
    left out (``m/s, ENU world frame`` -> ``m/s``); "" for :data:`DIMENSIONLESS`."""
    unit = unit.split(",", 1)[0].strip()
    if unit in DIMENSIONLESS:
        return ""
    return _POWER.sub(lambda m: "\u00b2" if m.group(1) == "2" else "\u00b3", unit)


def quantity(name: str) -> tuple[str, str]:
    """``(words, unit)`` of a metric or aggregate column or a dotted scenario key (the unit as
    :func:`unit_text` shows it, "" when none); ``(name, "")`` for a name none of them knows.
    A key of a per-link, per-sender or per-UAV table names the table: ``communication delay
    (comms.senders[0])``; a key without a label in the schema is its own words."""
    for table in (METRIC_LABELS, AGGREGATE_LABELS):
        if name in table:
            label, unit = table[name]
            return label, unit_text(unit)
    spec = key_spec(name)
    if spec is None:
        return name, ""
    if not spec.label:
        return name, unit_text(spec.unit)
    last = spec.path.rsplit(".", 1)[-1]
    if spec.path == name:
        return spec.label, unit_text(spec.unit)
    where = name[: -len(last) - 1] if name.endswith(f".{last}") else name
    return f"{spec.label} ({where})", unit_text(spec.unit)


def words(name: str) -> str:
    """:func:`quantity`'s words alone (for titles)."""
    return quantity(name)[0]


def axis_label(name: str) -> str:
    """An axis label: the words and the unit in brackets (``communication delay [s]``), the
    words alone for a dimensionless quantity (``packet loss probability``)."""
    label, unit = quantity(name)
    return f"{label} [{unit}]" if unit else label


def short_keys(keys: Sequence[str]) -> dict[str, str]:
    """Each dotted key by its last part (``comms.default.delay`` -> ``delay``), unless another
    of ``keys`` ends the same way: then in full."""
    last = {k: k.rsplit(".", 1)[-1] for k in keys}
    counts: dict[str, int] = {}
    for name in last.values():
        counts[name] = counts.get(name, 0) + 1
    return {k: name if counts[name] == 1 else k for k, name in last.items()}


def value_text(key: str, value: Any) -> str:
    """``key``'s ``value`` in a label, with its unit: ``0.1 s``, ``0.3``, ``"paper"`` as
    ``paper``, an array as its TOML literal; cut to :data:`MAX_VALUE_CHARS` characters."""
    if isinstance(value, bool) or value is None:
        text = {True: "true", False: "false", None: "absent"}[value]
    elif isinstance(value, numbers.Real):
        text = f"{value:g}"
    elif isinstance(value, (list, dict)):
        text = toml_literal(value)
    else:
        text = str(value)
    text = text if len(text) <= MAX_VALUE_CHARS else text[: MAX_VALUE_CHARS - 3] + "..."
    unit = quantity(key)[1] if isinstance(value, numbers.Real) and not isinstance(value, bool) else ""
    return f"{text} {unit}" if unit else text


def run_labels(differing: Mapping[str, Sequence[Any]], count: int, fallback: Sequence[str]) -> list[str]:
    """A name for each of ``count`` runs from the scenario keys in which they differ
    (``differing``: key -> the value in each run, as
    :func:`~uavform.orchestrator.analysis.runs.scenario_differences` gives): ``"delay=0.1 s,
    loss=0.3"`` (:func:`short_keys`, :func:`value_text`; at most :data:`MAX_LABEL_KEYS` keys,
    then ``...``). When
    no key differs, or the names would not tell the runs apart, ``fallback`` (e.g. the paths)."""
    if not differing:
        return list(fallback)
    shown = list(differing)[:MAX_LABEL_KEYS]
    short = short_keys(shown)
    more = ", ..." if len(differing) > MAX_LABEL_KEYS else ""
    labels = [", ".join(f"{short[k]}={value_text(k, differing[k][i])}" for k in shown) + more for i in range(count)]
    return labels if len(set(labels)) == count else list(fallback)


def checked_labels(labels: Sequence[str], count: int) -> list[str]:
    """Labels given for ``count`` runs (``compare --labels``): one per run, each 1 to
    :data:`MAX_LABEL_CHARS` printable characters, no two the same; ValueError (one line)."""
    labels = [str(label).strip() for label in labels]
    if len(labels) != count:
        raise ValueError(f"--labels: {len(labels)} label{'s' if len(labels) != 1 else ''} for {count} runs; "
                         f"give one per run, comma-separated")
    for label in labels:
        if not label or len(label) > MAX_LABEL_CHARS or not label.isprintable():
            raise ValueError(f"--labels: {label[:MAX_LABEL_CHARS]!r}: a label must be 1 to {MAX_LABEL_CHARS} "
                             f"printable characters")
    if len(set(labels)) != count:
        twice = next(label for label in labels if labels.count(label) > 1)
        raise ValueError(f"--labels: {twice!r} names two runs; give each run its own label")
    return labels
