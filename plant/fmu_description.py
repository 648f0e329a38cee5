"""The ``modelDescription.xml`` (FMI 2.0, Co-Simulation) of a :class:`uavform.plant.fmu_spec.ModelSpec`.

Written with :mod:`xml.etree.ElementTree`; deterministic (the same spec, GUID and source list
give the same bytes; no generation date). Units are declared with their SI base-unit decomposition where the unit
string is made of known atoms (``"N.m"``, ``"m/s2"``, ``"1/s"``, ...).
"""

from __future__ import annotations

import logging
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence

from uavform import __version__
from uavform.plant.fmu_spec import ModelSpec, value_references

__all__ = ["model_description"]

log = logging.getLogger(__name__)

# SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) and factor of the unit atoms we know.
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_ATOMS: dict[str, tuple[dict[str, int], float]] = {
    "kg": ({"kg": 1}, 1.0), "g": ({"kg": 1}, 1e-3), "m": ({"m": 1}, 1.0), "s": ({"s": 1}, 1.0),
    "A": ({"A": 1}, 1.0), "K": ({"K": 1}, 1.0), "mol": ({"mol": 1}, 1.0), "cd": ({"cd": 1}, 1.0),
    "rad": ({"rad": 1}, 1.0), "deg": ({"rad": 1}, math.pi / 180.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0), "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0), "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0), "Hz": ({"s": -1}, 1.0),
    "min": ({"s": 1}, 60.0), "h": ({"s": 1}, 3600.0),
}
_FACTOR = re.compile(r"^([A-Za-z]+)(-?\d+)?$")

# The dependencies of the outputs, as the C layer (plant/c/fmi2_cosimulation.c) computes them:
# after initialization the outputs are read from the state and the actuator values of the last
# inner step, and change only in fmi2DoStep; an input set between two steps acts from the next
# step on. So in step mode no output depends directly on an input (dependencies="").
_NO_FEEDTHROUGH = (" step mode: outputs depend on the state only (no direct feedthrough from an input;"
                   " an input acts from the next fmi2DoStep on) ")
# Before fmi2ExitInitializationMode the outputs are init(p) and actuators(x, u, p): no
# dependencies attribute, which in FMI 2.0 means "depends on all knowns" (inputs, parameters).
_INITIAL_DEPENDENCIES = " initialization: outputs depend on the parameters and inputs (all knowns) "


def _base_units(unit: str) -> tuple[dict[str, int], float] | None:
    """Base-unit exponents and factor of a unit string like "N.m", "m/s2", "1/s"; None if unknown."""
    exps: dict[str, int] = {}
    factor = 1.0
    for i, group in enumerate(unit.split("/")):
        sign = 1 if i == 0 else -1
        for part in group.split("."):
            if part == "1" and i == 0:
                continue
            match = _FACTOR.match(part)
            if not match or match.group(1) not in _ATOMS:
                return None
            atom, power = _ATOMS[match.group(1)], int(match.group(2) or 1) * sign
            for base, e in atom[0].items():
                exps[base] = exps.get(base, 0) + e * power
            factor *= atom[1] ** power
    return {b: e for b, e in exps.items() if e != 0}, factor


def _xml_float(value: float) -> str:
    return repr(float(value))


def model_description(spec: ModelSpec, guid: str, source_files: Sequence[str]) -> bytes:
    """modelDescription.xml (FMI 2.0, Co-Simulation) of ``spec``, UTF-8 with an XML declaration.

    ``source_files``: the C files listed under ``<SourceFiles>`` (compiled together they
    give the binary).
    """
    metadata = {field: getattr(spec, field) for field in ("author", "version", "copyright", "license")}
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": spec.model_name,
        "guid": guid,
        "description": spec.description,
        **{field: value for field, value in metadata.items() if value},
        "generationTool": f"uavform {__version__}",
        "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0",
    })
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.model_identifier,
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false",
    })
    sources = ET.SubElement(cs, "SourceFiles")
    for name in source_files:
        ET.SubElement(sources, "File", {"name": name})

    variables = spec.outputs + spec.inputs + spec.parameters
    units = sorted({v.unit for v in variables if v.unit})
    if units:
        unit_defs = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            element = ET.SubElement(unit_defs, "Unit", {"name": unit})
            base = _base_units(unit)
            if base is None:
                log.debug("unit %r: no SI base-unit decomposition known, declared without BaseUnit", unit)
                continue
            exps, factor = base
            attrs = {b: str(exps[b]) for b in _BASE if b in exps}
            if factor != 1.0:
                attrs["factor"] = _xml_float(factor)
            ET.SubElement(element, "BaseUnit", attrs)

    cats = ET.SubElement(root, "LogCategories")
    for name, text in (("logStatusError", "Errors (always reported)"),
                       ("logStatusWarning", "Warnings (always reported)"),
                       ("logCalls", "Trace of FMI calls (only when debug logging is on)")):
        ET.SubElement(cats, "Category", {"name": name, "description": text})

    start, stop, step = spec.default_experiment
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": _xml_float(start), "stopTime": _xml_float(stop), "stepSize": _xml_float(step),
    })

    vrs = value_references(spec)
    model_vars = ET.SubElement(root, "ModelVariables")
    roles = [(v, "output") for v in spec.outputs] + [(v, "input") for v in spec.inputs] \
        + [(v, "parameter") for v in spec.parameters]
    for v, causality in roles:
        attrs = {"name": v.name, "valueReference": str(vrs[v.name])}
        if v.description:
            attrs["description"] = v.description
        attrs["causality"] = causality
        if causality == "output":
            attrs.update(variability="continuous", initial="calculated")
        elif causality == "input":
            attrs["variability"] = "continuous"
        else:
            attrs.update(variability="fixed", initial="exact")
        sv = ET.SubElement(model_vars, "ScalarVariable", attrs)
        real: dict[str, str] = {}
        if v.unit:
            real["unit"] = v.unit
        if causality != "output":
            real["start"] = _xml_float(v.start if v.start is not None else 0.0)
        if v.min is not None and math.isfinite(v.min):
            real["min"] = _xml_float(v.min)
        if v.max is not None and math.isfinite(v.max):
            real["max"] = _xml_float(v.max)
        ET.SubElement(sv, "Real", real)

    structure = ET.SubElement(root, "ModelStructure")
    if spec.outputs:
        outputs = ET.SubElement(structure, "Outputs")
        outputs.append(ET.Comment(_NO_FEEDTHROUGH))
        initial = ET.SubElement(structure, "InitialUnknowns")
        initial.append(ET.Comment(_INITIAL_DEPENDENCIES))
        for i in range(len(spec.outputs)):
            ET.SubElement(outputs, "Unknown", {"index": str(i + 1), "dependencies": ""})
            ET.SubElement(initial, "Unknown", {"index": str(i + 1)})

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
