"""The host's toolchain for building an FMU: FMI 2.0 platform, shared-library suffix, C compiler and flags.

The binary of an FMI 2.0 FMU goes into ``binaries/<platform>/``, ``<platform>`` naming the
operating system and the pointer size (``linux64``, ``darwin64``, ``win64``, ...). uavform builds
for ``linux64`` (``.so``, tested) and ``darwin64`` (``.dylib``, macOS on x86_64 or arm64; the
flags are the usual ones but this is untested). The pointer size is the running Python's, since
FMPy loads the binary into this process. The C compiler is the ``cc`` argument, ``$CC``, or the
first of ``cc``, ``gcc``, ``clang`` on ``PATH``; it must answer ``--version``.
"""

from __future__ import annotations

import os
import platform
import shlex
import shutil
import struct
import subprocess
from dataclasses import dataclass

from uavform.plant.fmu_errors import NoCompilerError, UnsupportedPlatformError

__all__ = ["SUPPORTED_PLATFORMS", "BuildPlatform", "compiler_identity", "find_compiler", "host_platform",
           "select_platform"]

_COMMON_CFLAGS = ("-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-fvisibility=hidden")
_DEFAULT_COMPILERS = ("cc", "gcc", "clang")
_INSTALL_HINT = "set CC or install gcc or clang"
_FMI_SYSTEMS = {"linux": "linux", "darwin": "darwin", "windows": "win"}


@dataclass(frozen=True)
class BuildPlatform:
    """How to build and package the binary for one FMI 2.0 platform.

    ``name``: the folder under ``binaries/``; ``library_suffix``: of the shared library;
    ``cflags``/``ldflags``: compiler and linker flags (``-fvisibility=hidden``: only the fmi2*
    functions are exported).
    """

    name: str
    library_suffix: str
    cflags: tuple[str, ...]
    ldflags: tuple[str, ...]


SUPPORTED_PLATFORMS: dict[str, BuildPlatform] = {
    # no build id, so identical sources give an identical binary
    "linux64": BuildPlatform("linux64", ".so", ("-shared",) + _COMMON_CFLAGS, ("-Wl,--build-id=none", "-lm")),
    # ld64 derives the binary's UUID from its content
    "darwin64": BuildPlatform("darwin64", ".dylib", ("-dynamiclib",) + _COMMON_CFLAGS, ("-lm",)),
}
"""The platforms uavform builds FMUs for, by FMI 2.0 name."""


def select_platform(system: str, machine: str, pointer_bits: int) -> BuildPlatform:
    """The :class:`BuildPlatform` of a host: ``system`` as :func:`platform.system` gives it
    ("Linux", "Darwin", "Windows"), ``machine`` as :func:`platform.machine` ("x86_64", "arm64"),
    ``pointer_bits`` 32 or 64. Raises :class:`UnsupportedPlatformError` for any other platform."""
    if isinstance(pointer_bits, bool) or pointer_bits not in (32, 64):
        raise ValueError(f"pointer_bits must be 32 or 64, got {pointer_bits!r}")
    fmi_system = _FMI_SYSTEMS.get(system.lower())
    name = f"{fmi_system}{pointer_bits}" if fmi_system else None
    if name not in SUPPORTED_PLATFORMS:
        label = f"{system} {machine}".strip() + (f" ({name})" if name else f" ({pointer_bits}-bit)")
        raise UnsupportedPlatformError(
            f"platform {label} is not supported: uavform builds FMUs for {', '.join(SUPPORTED_PLATFORMS)}"
        )
    return SUPPORTED_PLATFORMS[name]


def host_platform() -> BuildPlatform:
    """The :class:`BuildPlatform` of this host (operating system, machine, this Python's pointer size)."""
    return select_platform(platform.system(), platform.machine(), struct.calcsize("P") * 8)


def find_compiler(cc: str | None = None) -> list[str]:
    """The C compiler command as argv: ``cc`` (may hold arguments, e.g. ``"ccache gcc"``),
    else ``$CC``, else the first of cc, gcc, clang on ``PATH``. Raises :class:`NoCompilerError`
    when the named program, or every default, is not found."""
    named = cc if cc is not None else os.environ.get("CC")
    if named:
        origin = "the cc argument" if cc is not None else "CC"
        argv = shlex.split(named)
        if not argv or shutil.which(argv[0]) is None:
            raise NoCompilerError(f"no C compiler found: {origin} = {named!r} is not a program; {_INSTALL_HINT}")
        return argv
    for name in _DEFAULT_COMPILERS:
        if shutil.which(name) is not None:
            return [name]
    raise NoCompilerError(
        f"no C compiler found: none of {', '.join(_DEFAULT_COMPILERS)} is on PATH; {_INSTALL_HINT}"
    )


def compiler_identity(compiler: list[str]) -> str:
    """First line of ``<compiler> --version``; :class:`NoCompilerError` if it does not run or fails."""
    command = shlex.join(compiler)
    try:
        proc = subprocess.run(compiler + ["--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NoCompilerError(f"C compiler {command!r} does not run ({exc}); {_INSTALL_HINT}") from None
    lines = [ln.strip() for ln in (proc.stdout or proc.stderr).splitlines() if ln.strip()]
    if proc.returncode != 0 or not lines:
        raise NoCompilerError(
            f"C compiler {command!r} does not work: `{command} --version` failed (exit {proc.returncode}); "
            f"{_INSTALL_HINT}"
        )
    return lines[0]
