"""Package a CasADi model (a :class:`uavform.plant.fmu_spec.ModelSpec`) as an FMI 2.0 Co-Simulation FMU.

The FMU holds

* ``modelDescription.xml`` (written here with :mod:`xml.etree.ElementTree`),
* ``binaries/linux64/<model_identifier>.so`` compiled with the system C compiler,
* ``sources/``: the CasADi-generated C code of the three model Functions
  (``<id>_casadi.c``/``.h``), the generated ``model_config.h``, the hand-written generic
  wrapper ``fmi2_cosimulation.c`` with ``model_interface.h`` (from ``plant/c/``) and the
  standard FMI 2.0 headers shipped with FMPy.

Value references (also written into ``model_config.h``): outputs ``0 .. n_out-1`` in
``spec.outputs`` order, then inputs ``n_out .. n_out+n_u-1`` in ``spec.inputs`` order, then
parameters in ``spec.parameters`` order; see :func:`value_references`.

Builds are reproducible (fixed zip timestamps and permissions, sorted entries, no build id)
and cached: the cache key is the sha256 of the generated sources, the compiler's
``--version`` line and the flags. The cache lives in ``$XDG_CACHE_HOME/uavform/fmu`` (or
``~/.cache/uavform/fmu``); a hit is logged at INFO as ``"cache hit"``, a compilation as
``"cache miss"``.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import casadi

from uavform.plant.fmu_spec import ModelSpec, Variable

__all__ = [
    "FmuBuildError",
    "build_fmu",
    "default_cache_dir",
    "fmu_sha256",
    "generate_sources",
    "value_references",
    "CFLAGS",
    "LDFLAGS",
    "PLATFORM",
]

log = logging.getLogger(__name__)

PLATFORM = "linux64"
"""FMI 2.0 platform folder the binary goes into."""

CFLAGS: tuple[str, ...] = (
    "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-fvisibility=hidden",
)
"""Compiler flags (``-fvisibility=hidden``: only the fmi2* functions are exported)."""

LDFLAGS: tuple[str, ...] = ("-Wl,--build-id=none", "-lm")
"""Linker flags (no build id, so identical sources give an identical binary)."""

_BUILDER_VERSION = "1"  # bump when the layout of the FMU changes, to invalidate caches
_WRAPPER_DIR = Path(__file__).with_name("c")
_WRAPPER_FILES = ("fmi2_cosimulation.c", "model_interface.h")
_FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_COMPILE_TIMEOUT_S = 900.0


class FmuBuildError(RuntimeError):
    """The FMU could not be built (no compiler, compile error, bad generated code)."""


# --- public helpers ----------------------------------------------------------------------------


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/uavform/fmu``, or ``~/.cache/uavform/fmu`` if XDG_CACHE_HOME is unset."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "uavform" / "fmu"


def value_references(spec: ModelSpec) -> dict[str, int]:
    """FMI value reference of every variable by name: outputs, then inputs, then parameters."""
    ordered = spec.outputs + spec.inputs + spec.parameters
    return {v.name: vr for vr, v in enumerate(ordered)}


def fmu_sha256(path: Path | str) -> str:
    """Hex sha256 of the file at ``path`` (an FMU, for reproducibility checks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def generate_sources(spec: ModelSpec) -> dict[str, bytes]:
    """All text files of the FMU except the binary: ``{"modelDescription.xml": ..., "sources/...": ...}``.

    Deterministic: the same spec gives the same bytes. The GUID is derived from the sha256
    of everything else.
    """
    files: dict[str, bytes] = {}
    for name, text in _casadi_sources(spec).items():
        files[f"sources/{name}"] = text
    files["sources/model_config.h"] = _model_config(spec, _GUID_PLACEHOLDER).encode()
    for name in _WRAPPER_FILES:
        files[f"sources/{name}"] = (_WRAPPER_DIR / name).read_bytes()
    header_dir = _fmi_header_dir()
    for name in _FMI_HEADERS:
        files[f"sources/{name}"] = (header_dir / name).read_bytes()
    files["modelDescription.xml"] = _model_description(spec, _GUID_PLACEHOLDER)

    guid = "{" + str(uuid.UUID(bytes=bytes.fromhex(_digest(files))[:16], version=4)) + "}"
    for name in ("sources/model_config.h", "modelDescription.xml"):
        files[name] = files[name].replace(_GUID_PLACEHOLDER.encode(), guid.encode())
    return files


# --- build --------------------------------------------------------------------------------------


def build_fmu(
    spec: ModelSpec,
    out: Path | None = None,
    *,
    cache_dir: Path | None = None,
    cc: str | None = None,
) -> Path:
    """Build (or fetch from the cache) the FMU of ``spec`` and copy it to ``out``.

    ``out``: target file, default ``build/<model_identifier>.fmu`` under the current
    directory (an existing directory means ``<out>/<model_identifier>.fmu``); written
    atomically. ``cache_dir``: default :func:`default_cache_dir`. ``cc``: the C compiler
    command, default ``$CC`` or ``cc`` (may contain arguments, e.g. ``"ccache gcc"``).
    Returns the path of the FMU. Raises :class:`FmuBuildError` if there is no compiler or the
    code does not compile.
    """
    ident = spec.model_identifier
    target = Path(out) if out is not None else Path("build") / f"{ident}.fmu"
    if target.is_dir():
        target = target / f"{ident}.fmu"
    cache_root = Path(cache_dir) if cache_dir is not None else default_cache_dir()

    compiler = _resolve_compiler(cc)
    compiler_id = _compiler_identity(compiler)

    t0 = time.perf_counter()
    files = generate_sources(spec)
    key_material = "\n".join(
        [f"uavform-fmu-builder {_BUILDER_VERSION}", compiler_id, shlex.join(compiler[1:]),
         " ".join(CFLAGS), " ".join(LDFLAGS), _digest(files)]
    )
    key = hashlib.sha256(key_material.encode()).hexdigest()
    cached = cache_root / key / f"{ident}.fmu"

    if cached.is_file():
        log.info("cache hit: %s (key %s)", cached, key[:12])
    else:
        log.info("cache miss: building %s.fmu with %s (key %s)", ident, compiler_id, key[:12])
        binary = _compile(files, ident, compiler)
        cached.parent.mkdir(parents=True, exist_ok=True)
        _write_atomically(cached, lambda fh: _write_zip(fh, files, ident, binary))
        log.info("built %s in %.2f s", cached, time.perf_counter() - t0)

    target.parent.mkdir(parents=True, exist_ok=True)
    with open(cached, "rb") as src:
        _write_atomically(target, lambda fh: shutil.copyfileobj(src, fh))
    log.info("FMU %s ready: %s", ident, target)
    return target


def _resolve_compiler(cc: str | None) -> list[str]:
    """The compiler command as argv, from ``cc``, ``$CC`` or ``cc``; checks it exists."""
    origin = "cc argument" if cc is not None else ("$CC" if os.environ.get("CC") else "default")
    command = cc if cc is not None else (os.environ.get("CC") or "cc")
    argv = shlex.split(command)
    if not argv or shutil.which(argv[0]) is None:
        raise FmuBuildError(
            f"C compiler {command!r} ({origin}) not found; install one (e.g. `apt-get install gcc`) "
            f"or point CC at it"
        )
    return argv


def _compiler_identity(compiler: list[str]) -> str:
    """First line of ``<cc> --version``."""
    try:
        proc = subprocess.run(compiler + ["--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise FmuBuildError(f"C compiler {shlex.join(compiler)!r} does not run: {exc}") from None
    lines = [ln.strip() for ln in (proc.stdout or proc.stderr).splitlines() if ln.strip()]
    if proc.returncode != 0 or not lines:
        raise FmuBuildError(f"C compiler {shlex.join(compiler)!r} --version failed (exit {proc.returncode})")
    return lines[0]


def _compile(files: dict[str, bytes], ident: str, compiler: list[str]) -> bytes:
    """Compile the sources into the shared library; returns its bytes."""
    if not sys.platform.startswith("linux"):
        log.warning("building on %s, but the binary is packaged as %s", sys.platform, PLATFORM)
    with tempfile.TemporaryDirectory(prefix=f"uavform-fmu-{ident}-") as tmp:
        src_dir = Path(tmp) / "sources"
        src_dir.mkdir()
        for name, data in files.items():
            if name.startswith("sources/"):
                (src_dir / name.removeprefix("sources/")).write_bytes(data)
        c_files = sorted(n.removeprefix("sources/") for n in files if n.endswith(".c"))
        # relative paths and a fixed cwd keep the temporary directory out of the binary
        argv = compiler + list(CFLAGS) + ["-I."] + c_files + ["-o", f"../{ident}.so"] + list(LDFLAGS)
        log.debug("compiling: %s (in %s)", shlex.join(argv), src_dir)
        try:
            proc = subprocess.run(argv, cwd=src_dir, capture_output=True, text=True,
                                  timeout=_COMPILE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise FmuBuildError(
                f"compiling {ident}.fmu took longer than {_COMPILE_TIMEOUT_S:.0f} s"
            ) from None
        except OSError as exc:
            raise FmuBuildError(f"C compiler {shlex.join(compiler)!r} could not be started: {exc}") from None
        _report_warnings(proc.stderr, ident)
        if proc.returncode != 0:
            raise FmuBuildError(f"compiling {ident}.fmu failed: {_first_error_line(proc.stderr)}")
        return (Path(tmp) / f"{ident}.so").read_bytes()


def _report_warnings(stderr: str, ident: str) -> None:
    """Wrapper warnings at WARNING (it should compile cleanly), generated-code ones at DEBUG."""
    if not stderr.strip():
        return
    ours = _WRAPPER_FILES + ("model_config.h",)
    wrapper = [ln for ln in stderr.splitlines() if ln.startswith(ours) and "warning" in ln]
    for line in wrapper:
        log.warning("compiler: %s", line)
    log.debug("compiler output for %s:\n%s", ident, stderr.rstrip())


def _first_error_line(stderr: str) -> str:
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    for line in lines:
        if re.search(r"\b(error|fatal error)\b", line, re.IGNORECASE):
            return line
    return lines[0] if lines else "(no compiler output)"


def _write_zip(fh: BinaryIO, files: dict[str, bytes], ident: str, binary: bytes) -> None:
    """The FMU archive: sorted entries, fixed timestamps and permissions."""
    entries = dict(files)
    entries[f"binaries/{PLATFORM}/{ident}.so"] = binary
    with zipfile.ZipFile(fh, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, so that external_attr means Unix permissions
            mode = 0o755 if name.endswith(".so") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, entries[name], compresslevel=9)


def _write_atomically(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write a file through ``write(fh)`` to a temporary name next to ``path``, then rename.

    The file gets the usual ``0o666 & ~umask`` permissions (mkstemp alone would leave 0o600).
    """
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp_name, 0o666 & ~_umask())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _digest(files: dict[str, bytes]) -> str:
    """sha256 over the sorted (name, content) pairs."""
    digest = hashlib.sha256()
    for name in sorted(files):
        data = files[name]
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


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
        f"/* model_config.h: generated by plant.fmu_build for model {spec.model_identifier}; do not edit.",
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


# --- modelDescription.xml -----------------------------------------------------------------------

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


def _model_description(spec: ModelSpec, guid: str) -> bytes:
    """modelDescription.xml (FMI 2.0, Co-Simulation) of ``spec``."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": spec.model_name,
        "guid": guid,
        "description": spec.description,
        "generationTool": "uavform",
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
    for name in ("fmi2_cosimulation.c", f"{spec.model_identifier}_casadi.c"):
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
        initial = ET.SubElement(structure, "InitialUnknowns")
        for i in range(len(spec.outputs)):
            ET.SubElement(outputs, "Unknown", {"index": str(i + 1)})
            ET.SubElement(initial, "Unknown", {"index": str(i + 1)})

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
