"""Build a CasADi model (a :class:`uavform.plant.fmu_spec.ModelSpec`) into an FMI 2.0 Co-Simulation FMU.

This module compiles, caches and zips; the content comes from

* :mod:`uavform.plant.fmu_codegen`: the C sources (CasADi-generated model code, the generated
  ``model_config.h``, the generic wrapper ``plant/c/fmi2_cosimulation.c`` with
  ``model_interface.h``, and the standard FMI 2.0 headers shipped with FMPy),
* :mod:`uavform.plant.fmu_description`: ``modelDescription.xml``.

The FMU holds ``modelDescription.xml``, the binary compiled with the system C compiler for this
host (``binaries/linux64/<model_identifier>.so``; platform, library suffix, compiler and flags:
:mod:`uavform.plant.fmu_toolchain`), and the C sources under ``sources/``. Value references:
:func:`uavform.plant.fmu_spec.value_references` (re-exported here).

Builds are reproducible (fixed zip timestamps and permissions, sorted entries, no build id)
and cached: the cache key is the sha256 of the generated sources, the platform, the compiler's
``--version`` line and the flags. The cache lives in ``$XDG_CACHE_HOME/uavform/fmu`` (or
``~/.cache/uavform/fmu``); a hit is logged at INFO as ``"cache hit"``, a compilation as
``"cache miss"``.
"""

from __future__ import annotations

import hashlib
import logging
import re
import shlex
import shutil
import subprocess
import tempfile
import time
import uuid
import zipfile
from pathlib import Path

from uavform.atomic_files import write_atomically
from uavform.caches import cache_root
from uavform.plant.fmu_codegen import CONFIG_HEADER, WRAPPER_FILES, c_sources, translation_units
from uavform.plant.fmu_description import model_description
from uavform.plant.fmu_errors import BuildHostError, FmuBuildError
from uavform.plant.fmu_spec import ModelSpec, value_references
from uavform.plant.fmu_toolchain import BuildPlatform, compiler_identity, find_compiler, host_platform

__all__ = [
    "BuildHostError",
    "FmuBuildError",
    "build_fmu",
    "cached_fmu",
    "default_cache_dir",
    "fmu_sha256",
    "generate_sources",
    "value_references",
]

log = logging.getLogger(__name__)

_BUILDER_VERSION = "1"  # bump when the layout of the FMU changes, to invalidate caches
_GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_COMPILE_TIMEOUT_S = 900.0


# --- public helpers ----------------------------------------------------------------------------


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/uavform/fmu``, or ``~/.cache/uavform/fmu`` if XDG_CACHE_HOME is unset."""
    return cache_root() / "fmu"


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
    files = {f"sources/{name}": data for name, data in c_sources(spec, _GUID_PLACEHOLDER).items()}
    files["modelDescription.xml"] = model_description(spec, _GUID_PLACEHOLDER, translation_units(spec))

    guid = "{" + str(uuid.UUID(bytes=bytes.fromhex(_digest(files))[:16], version=4)) + "}"
    for name in (f"sources/{CONFIG_HEADER}", "modelDescription.xml"):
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
    atomically. ``cache_dir`` and ``cc``: as for :func:`cached_fmu`. Returns the path of the
    FMU. Raises what :func:`cached_fmu` raises.
    """
    ident = spec.model_identifier
    target = Path(out) if out is not None else Path("build") / f"{ident}.fmu"
    if target.is_dir():
        target = target / f"{ident}.fmu"
    cached = cached_fmu(spec, cache_dir=cache_dir, cc=cc)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(target, lambda tmp: shutil.copyfile(cached, tmp))
    log.info("FMU %s ready: %s", ident, target)
    return target


def cached_fmu(spec: ModelSpec, *, cache_dir: Path | None = None, cc: str | None = None) -> Path:
    """The FMU of ``spec`` in the cache, built first if it is not there; returns its path.

    Read it, do not modify it (build_fmu copies it out). ``cache_dir``: default
    :func:`default_cache_dir`. ``cc``: the C compiler command, default ``$CC`` or the first
    of cc, gcc, clang on ``PATH`` (may contain arguments, e.g. ``"ccache gcc"``). Raises
    :class:`BuildHostError` (one line) before any work if this host has no usable compiler or
    is not a supported platform, :class:`FmuBuildError` if the code does not compile.
    """
    ident = spec.model_identifier
    cache_root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    host = host_platform()
    compiler = find_compiler(cc)
    compiler_id = compiler_identity(compiler)

    t0 = time.perf_counter()
    files = generate_sources(spec)
    key_material = "\n".join(
        [f"uavform-fmu-builder {_BUILDER_VERSION}", host.name, compiler_id, shlex.join(compiler[1:]),
         " ".join(host.cflags), " ".join(host.ldflags), _digest(files)]
    )
    key = hashlib.sha256(key_material.encode()).hexdigest()
    cached = cache_root / key / f"{ident}.fmu"

    if cached.is_file():
        log.info("cache hit: %s (key %s)", cached, key[:12])
    else:
        log.info("cache miss: building %s.fmu with %s (key %s)", ident, compiler_id, key[:12])
        binary = _compile(files, ident, compiler, host)
        binary_name = f"binaries/{host.name}/{ident}{host.library_suffix}"
        cached.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(cached, lambda tmp: _write_zip(tmp, files, binary_name, binary))
        log.info("built %s in %.2f s", cached, time.perf_counter() - t0)
    return cached


def _compile(files: dict[str, bytes], ident: str, compiler: list[str], host: BuildPlatform) -> bytes:
    """Compile the sources into the shared library for ``host``; returns its bytes."""
    library = f"{ident}{host.library_suffix}"
    with tempfile.TemporaryDirectory(prefix=f"uavform-fmu-{ident}-") as tmp:
        src_dir = Path(tmp) / "sources"
        src_dir.mkdir()
        for name, data in files.items():
            if name.startswith("sources/"):
                (src_dir / name.removeprefix("sources/")).write_bytes(data)
        c_files = sorted(n.removeprefix("sources/") for n in files if n.endswith(".c"))
        # relative paths and a fixed cwd keep the temporary directory out of the binary
        argv = compiler + list(host.cflags) + ["-I."] + c_files + ["-o", f"../{library}"] + list(host.ldflags)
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
        return (Path(tmp) / library).read_bytes()


def _report_warnings(stderr: str, ident: str) -> None:
    """Wrapper warnings at WARNING (it should compile cleanly), generated-code ones at DEBUG."""
    if not stderr.strip():
        return
    ours = WRAPPER_FILES + (CONFIG_HEADER,)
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


def _write_zip(path: Path, files: dict[str, bytes], binary_name: str, binary: bytes) -> None:
    """The FMU archive: sorted entries, fixed timestamps and permissions (the binary 0755)."""
    entries = dict(files)
    entries[binary_name] = binary
    with zipfile.ZipFile(path, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, so that external_attr means Unix permissions
            mode = 0o755 if name == binary_name else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, entries[name], compresslevel=9)


def _digest(files: dict[str, bytes]) -> str:
    """sha256 over the sorted (name, content) pairs."""
    digest = hashlib.sha256()
    for name in sorted(files):
        data = files[name]
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()
