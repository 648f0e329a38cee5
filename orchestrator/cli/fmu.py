"""``uavform build-fmu`` (the tilt-rotor plant FMU, cached) and ``uavform check-fmu`` (its unit
checks as a pass/fail table)."""

from __future__ import annotations

import argparse
from pathlib import Path

from uavform.orchestrator.cli.arguments import AddCommand
from uavform.orchestrator.cli.exit_codes import EXIT_FAILED, EXIT_OK, InputError

__all__ = ["build_fmu_command", "check_fmu_command", "register"]


def build_fmu_command(args: argparse.Namespace) -> int:
    """Build the FMU (at ``--out``, default the build cache) and print its path and sha256."""
    from uavform.plant.fmu_build import build_fmu, fmu_sha256
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    path = build_fmu(tiltrotor_spec(), Path(args.out) if args.out else None)
    print(f"{path}  sha256 {fmu_sha256(path)}")
    return EXIT_OK


def check_fmu_command(args: argparse.Namespace) -> int:
    """Run the FMU checks on ``PATH`` (default: the cached tilt-rotor FMU); exit 1 if one fails."""
    from uavform.plant.checks import run_checks
    from uavform.plant.fmu_build import cached_fmu
    from uavform.plant.fmu_runner import ExtractedFMU
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    if args.path is None:
        path = cached_fmu(tiltrotor_spec())  # checked where it is: nothing written here
    else:
        path = Path(args.path)
        if not path.exists() and not path.is_symlink():
            raise InputError(f"no FMU at {path}")
    try:
        fmu = ExtractedFMU(path)  # checks the file first: ValueError "<path>: <problem>"
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - FMPy raises many kinds for a bad file
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise InputError(f"{path}: not a readable FMU: {first}") from None
    with fmu:
        results = run_checks(fmu)
    width = max(len(r.name) for r in results)
    print(f"FMU checks of {path}")
    for r in results:
        print(f"  {'PASS' if r.passed else 'FAIL'}  {r.name:<{width}}  {r.detail}")
    failed = sum(not r.passed for r in results)
    print(f"{len(results) - failed} passed, {failed} failed")
    return EXIT_OK if failed == 0 else EXIT_FAILED


def register(add: AddCommand) -> None:
    """``uavform build-fmu [--out PATH]`` and ``uavform check-fmu [PATH]``."""
    build = add(
        "build-fmu", build_fmu_command, help="build the tilt-rotor plant FMU (FMI 2.0 Co-Simulation)",
        description="Generate the plant's C code from its CasADi model, compile it with the "
        "system C compiler and package it as an FMI 2.0 Co-Simulation FMU (cached by a hash "
        "of the generated sources).",
    )
    build.add_argument("--out", default=None, help="where to write the FMU (default: build/TiltRotorUAV.fmu)")
    check = add(
        "check-fmu", check_fmu_command, help="run the FMU unit checks and print a pass/fail table",
        description="Run the plant FMU checks (validation, lifecycle, hover, lateral steps, "
        "saturations, independence, determinism, agreement with the CasADi model, parameter "
        "range) on the FMU at PATH, or on the tilt-rotor FMU in the build cache (built if needed).",
    )
    check.add_argument("path", nargs="?", default=None,
                       help="FMU file (default: the tilt-rotor FMU from the build cache, built if needed)")
