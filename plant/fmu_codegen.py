"""The C sources of an FMU: CasADi-generated model code and the glue to the generic FMI layer.

For a :class:`uavform.plant.fmu_spec.ModelSpec` this module writes

* ``<id>_casadi.c``/``.h``: the C code CasADi generates for the spec's init, step and
  actuators Functions (renamed ``<id>_init``, ``<id>_step``, ``<id>_actuators``),
* ``model_config.h``: sizes, value references, start values, ranges and Function names, the
  configuration the hand-written, model-independent wrapper compiles against,

and collects the wrapper itself (``fmi2_cosimulation.c`` with ``model_interface.h``, from
``plant/c/``) and the standard FMI 2.0 headers shipped with FMPy. Everything here is
deterministic: the same spec gives the same bytes.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import casadi

from uavform.plant.fmu_errors import FmuBuildError
from uavform.plant.fmu_spec import ModelSpec, Variable, value_references

__all__ = ["CONFIG_HEADER", "WRAPPER_FILES", "c_sources", "translation_units"]

CONFIG_HEADER = "model_config.h"
"""Name of the generated configuration header."""

WRAPPER_FILES = ("fmi2_cosimulation.c", "model_interface.h")
"""The hand-written FMI 2.0 Co-Simulation layer, in ``plant/c/``."""

_WRAPPER_DIR = Path(__file__).with_name("c")
_FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


def translation_units(spec: ModelSpec) -> tuple[str, str]:
    """The C files compiled into the binary: the wrapper, then the CasADi code."""
    return WRAPPER_FILES[0], f"{spec.model_identifier}_casadi.c"


def c_sources(spec: ModelSpec, guid: str) -> dict[str, bytes]:
    """Every C source and header of the FMU of ``spec`` by file name (no directory).

    ``guid`` is written into ``model_config.h`` (the wrapper checks it at instantiation).
    """
    files = _casadi_sources(spec)
    files[CONFIG_HEADER] = _model_config(spec, guid).encode()
    for name in WRAPPER_FILES:
        files[name] = (_WRAPPER_DIR / name).read_bytes()
    header_dir = _fmi_header_dir()
    for name in _FMI_HEADERS:
        files[name] = (header_dir / name).read_bytes()
    return files


def _fmi_header_dir() -> Path:
    """FMPy's copy of the standard FMI 2.0 headers."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in _FMI_HEADERS if not (path / h).is_file()]
    if missing:
        raise FmuBuildError(f"FMI 2.0 headers {', '.join(missing)} not found in {path} (reinstall fmpy)")
    return path


# --- CasADi code generation ---------------------------------------------------------------------


def _fn_names(spec: ModelSpec) -> tuple[str, str, str]:
    ident = spec.model_identifier
    return f"{ident}_init", f"{ident}_step", f"{ident}_actuators"


def _renamed(fn: casadi.Function, name: str) -> casadi.Function:
    """``fn`` under a new name, with dense outputs (the wrapper passes dense arrays)."""
    if fn.is_a("SXFunction"):
        args = fn.sx_in()
    else:
        args = fn.mx_in()
    outs = [casadi.densify(o) for o in fn.call(args)]
    return casadi.Function(name, args, outs, fn.name_in(), fn.name_out())


def _casadi_sources(spec: ModelSpec) -> dict[str, bytes]:
    """``{"<id>_casadi.c": ..., "<id>_casadi.h": ...}`` for the init, step and actuators Functions."""
    base = f"{spec.model_identifier}_casadi"
    gen = casadi.CodeGenerator(base, {"with_header": True, "with_export": False, "verbose": False})
    with tempfile.TemporaryDirectory(prefix="uavform-casadi-") as tmp:
        try:
            for fn, name in zip((spec.init, spec.step, spec.actuators), _fn_names(spec)):
                gen.add(_renamed(fn, name))
            gen.generate(tmp + os.sep)
        except RuntimeError as exc:  # e.g. a Function type CasADi cannot generate C code for
            first = next((ln.strip() for ln in str(exc).splitlines() if ln.strip()), "unknown error")
            raise FmuBuildError(
                f"CasADi code generation failed for {spec.model_identifier}: {first}"
            ) from None
        out = {}
        for suffix in (".c", ".h"):
            path = Path(tmp) / f"{base}{suffix}"
            if not path.is_file():
                raise FmuBuildError(f"CasADi did not generate {path.name}")
            out[path.name] = path.read_bytes()
    return out


# --- model_config.h -----------------------------------------------------------------------------


def _c_string(text: str) -> str:
    """``text`` as a C string literal (UTF-8, non-ASCII and control bytes as octal escapes)."""
    parts = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        if ch in '"\\':
            parts.append("\\" + ch)
        elif 32 <= byte < 127 and ch != "?":  # '?' escaped to avoid trigraphs
            parts.append(ch)
        else:
            parts.append(f"\\{byte:03o}")
    return '"' + "".join(parts) + '"'


def _c_double(value: float) -> str:
    """A round-tripping C double literal."""
    if not math.isfinite(value):
        raise ValueError(f"cannot write {value} as a C literal")
    text = repr(float(value))
    return text if any(c in text for c in ".en") else text + ".0"


def _c_variable(v: Variable) -> str:
    has_min = v.min is not None and math.isfinite(v.min)
    has_max = v.max is not None and math.isfinite(v.max)
    return (
        f"{{{_c_string(v.name)}, {_c_string(v.unit)}, {_c_double(v.start or 0.0)}, "
        f"{int(has_min)}, {_c_double(v.min) if has_min else '0.0'}, {int(v.min_exclusive and has_min)}, "
        f"{int(has_max)}, {_c_double(v.max) if has_max else '0.0'}}}"
    )


def _model_config(spec: ModelSpec, guid: str) -> str:
    """The generated configuration header the wrapper compiles against."""
    vrs = value_references(spec)
    n_out, n_u = len(spec.outputs), len(spec.inputs)
    init, step, act = _fn_names(spec)
    lines = [
        f"/* model_config.h: generated by plant.fmu_codegen for model {spec.model_identifier}; do not edit.",
        f" * Value references: outputs {0}..{n_out - 1}, inputs {n_out}..{n_out + n_u - 1},",
        f" * parameters {n_out + n_u}..{n_out + n_u + spec.n_p - 1} (empty ranges mean none). */",
        "#ifndef MODEL_CONFIG_H",
        "#define MODEL_CONFIG_H",
        "",
        '#include "model_interface.h"',
        f'#include "{spec.model_identifier}_casadi.h"',
        "",
        f"#define MODEL_IDENTIFIER_STRING {_c_string(spec.model_identifier)}",
        f'#define MODEL_GUID "{guid}"',
        f"#define MODEL_N_X {spec.n_x}",
        f"#define MODEL_N_U {spec.n_u}",
        f"#define MODEL_N_P {spec.n_p}",
        f"#define MODEL_N_ACT {spec.n_act}",
        f"#define MODEL_N_OUTPUTS {n_out}",
        f"#define MODEL_N_ORDERED_PAIRS {len(spec.ordered_pairs)}",
        f"#define MODEL_INNER_STEP {_c_double(spec.inner_step)} /* s */",
        "",
        "#define MODEL_VR_OUTPUTS 0",
        f"#define MODEL_VR_INPUTS {n_out}",
        f"#define MODEL_VR_PARAMETERS {n_out + n_u}",
        "",
        f"#define MODEL_FN_INIT {init}",
        f"#define MODEL_FN_STEP {step}",
        f"#define MODEL_FN_ACTUATORS {act}",
        "",
        "static const model_output_t MODEL_OUTPUTS[MODEL_ARRAY_LEN(MODEL_N_OUTPUTS)] = {",
    ]
    for v in spec.outputs:
        source = "MODEL_SOURCE_STATE" if v.source == "state" else "MODEL_SOURCE_ACTUATOR"
        entry = f"{{{_c_string(v.name)}, {_c_string(v.unit)}, {source}, {v.index}}}"
        lines.append(f"    /* vr {vrs[v.name]} */ {entry},")
    if not spec.outputs:
        lines.append('    {"", "", MODEL_SOURCE_STATE, 0} /* none */')
    lines += ["};", "", "static const model_variable_t MODEL_INPUTS[MODEL_ARRAY_LEN(MODEL_N_U)] = {",
              "    /* name, unit, start, has_min, min, min_exclusive, has_max, max */"]
    for v in spec.inputs:
        lines.append(f"    /* vr {vrs[v.name]} */ {_c_variable(v)},")
    if not spec.inputs:
        lines.append('    {"", "", 0.0, 0, 0.0, 0, 0, 0.0} /* none */')
    lines += ["};", "", "static const model_variable_t MODEL_PARAMETERS[MODEL_ARRAY_LEN(MODEL_N_P)] = {"]
    for v in spec.parameters:
        lines.append(f"    /* vr {vrs[v.name]} */ {_c_variable(v)},")
    if not spec.parameters:
        lines.append('    {"", "", 0.0, 0, 0.0, 0, 0, 0.0} /* none */')
    lines += ["};", "", "/* parameter pairs p[lower] <= p[upper] (indices into MODEL_PARAMETERS) */",
              "static const model_ordered_pair_t "
              "MODEL_ORDERED_PAIRS[MODEL_ARRAY_LEN(MODEL_N_ORDERED_PAIRS)] = {"]
    index = {v.name: k for k, v in enumerate(spec.parameters)}
    for lower, upper in spec.ordered_pairs:
        lines.append(f"    /* {lower} <= {upper} */ {{{index[lower]}, {index[upper]}}},")
    if not spec.ordered_pairs:
        lines.append("    {0, 0} /* none */")
    lines += ["};", "", "#endif /* MODEL_CONFIG_H */", ""]
    return "\n".join(lines)
