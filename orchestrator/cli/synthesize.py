"""``uavform synthesize``: the formation gains of a scenario, synthesized (Theorem 1, through the
synthesis cache) or the paper's, and their certificate or analysis, as a table or one JSON object."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from uavform.controller.solvers import DEFAULT_SOLVER, SOLVERS
from uavform.orchestrator.cli.arguments import AddCommand, json_argument, scenario_argument
from uavform.orchestrator.cli.exit_codes import EXIT_FAILED, EXIT_OK, exit_for
from uavform.orchestrator.cli.inputs import scenario_of
from uavform.orchestrator.cli.tables import frequency, matrix_rows, print_table

if TYPE_CHECKING:
    from uavform.controller.paper_gains import PaperGainsEvaluation
    from uavform.controller.synthesis import SynthesisResult

__all__ = ["register", "synthesize_command"]


def synthesize_command(args: argparse.Namespace) -> int:
    """Design (or, with ``--gains paper``, evaluate) the gains; exit 1 for unstable paper gains."""
    from uavform.controller.paper_gains import PaperGainsEvaluation
    from uavform.orchestrator.cosim.gains import judged_gains

    scenario = scenario_of(args)
    try:
        design = judged_gains(scenario, gains=args.gains, solver=args.solver)
    except Exception as exc:  # noqa: BLE001 - exit_for re-raises what its table does not know
        return exit_for(exc, args.command, scenario.name)
    if args.json:
        print(json.dumps(design.as_dict()))
    elif isinstance(design, PaperGainsEvaluation):
        _print_paper(design, scenario.name)
    else:
        _print_synthesized(design, scenario.name)
    return EXIT_FAILED if isinstance(design, PaperGainsEvaluation) and not design.stable else EXIT_OK


def _gain_rows(design: SynthesisResult | PaperGainsEvaluation) -> list[tuple[str, str]]:
    """Kr's and Kc's rows under their names."""
    return [(name if i == 0 else "", row) for name, K in (("Kr", design.Kr), ("Kc", design.Kc))
            for i, row in enumerate(matrix_rows(K))]


def _print_paper(design: PaperGainsEvaluation, name: str) -> None:
    analysis = design.analysis
    print_table(f"Published gains of the paper (Eqs. 25-26) on scenario '{name}'", [
        *_gain_rows(design),
        ("closed loop", "stable" if analysis.stable else "UNSTABLE"),
        ("spectral abscissa", f"{analysis.spectral_abscissa:.6f} 1/s"),
        ("slowest time constant", f"{analysis.slowest_time_constant:.3f} s"),
        ("H-inf norm Omega -> z", "unbounded" if analysis.hinf_norm is None
         else f"{analysis.hinf_norm:.6f} (peak at {frequency(analysis.peak_frequency)})"),
        *_bound_rows(design),
    ])


def _bound_rows(design: PaperGainsEvaluation) -> list[tuple[str, str]]:
    """The bound Theorem 1's LMI certifies for the given gains, and its check."""
    bound = design.bound
    if bound is None:
        return [("gamma (LMI bound)", "none: no Lyapunov matrix I_N (x) J^-1 certifies these gains")]
    return [("gamma (LMI bound)", f"{bound.gamma:.6f}  (>= H-inf norm; mu = {bound.mu:.6f})"),
            ("  LMI max eigenvalue", f"{bound.lmi_max_eig:.3e}  (< 0)"),
            ("  J min eigenvalue", f"{bound.J_min_eig:.3e}  (> 0)")]


def _print_synthesized(result: SynthesisResult, name: str) -> None:
    cert = result.certificate
    print_table(f"H-infinity formation gains (Theorem 1) for scenario '{name}'", [
        *_gain_rows(result),
        ("mu", f"{result.mu:.6f}"),
        ("gamma = sqrt(mu)", f"{result.gamma:.6f}"),
        ("backend", result.solver + (f" (fallback: {result.fallback_reason})"
                                     if result.fallback_reason else "")),
        ("certificate", "PASSED" if cert.passed else "FAILED: " + "; ".join(cert.failures)),
        ("  LMI max eigenvalue", f"{cert.lmi_max_eig:.3e}  (< 0)"),
        ("  J min eigenvalue", f"{cert.J_min_eig:.3e}  (> 0)"),
        ("  spectral abscissa", f"{cert.spectral_abscissa:.6f} 1/s  (< 0)"),
        ("  true H-inf norm", f"{cert.hinf_norm:.6f}  (<= gamma)"),
        *_constraint_rows(result),
        ("depth weight", "1 (the paper's Lyapunov matrix)" if result.depth_weight == 1
         else f"{result.depth_weight:g} (P = diag(rho^(d_i - d_max)) (x) J^-1, docs/synthesis.md)"),
        ("time", f"{result.seconds:.3f} s"),
    ])


def _constraint_rows(result: SynthesisResult) -> list[tuple[str, str]]:
    """The design constraints, whether they were active, and the pole figures against them."""
    cert = result.certificate
    c = cert.constraints
    if c is None:
        return [("constraints", "none")]
    asked = [f"|lambda| <= {c.max_frequency:g} rad/s" if c.max_frequency != float("inf") else "",
             f"Re(lambda) <= -{c.min_decay:g} 1/s" if c.min_decay else "",
             f"damping >= {c.min_damping:g}" if c.min_damping else "",
             f"||[Kr; Kc]|| <= {c.max_gain:g}" if c.max_gain is not None else ""]
    return [("constraints", ", ".join(a for a in asked if a) + ("  (active: imposed)" if result.constrained
                                                                 else "  (inactive: the free optimum meets them)")),
            ("  largest |lambda|", f"{cert.max_frequency:.3f} rad/s"),
            ("  smallest damping", f"{cert.min_damping:.4f}"),
            ("  gain norm", f"{cert.gain_norm:.3f}")]


def register(add: AddCommand) -> None:
    """``uavform synthesize [SCENARIO] [--solver S] [--gains paper] [--json]``."""
    synth = add(
        "synthesize", synthesize_command,
        help="design the formation gains (H-infinity, Theorem 1) and certify them",
        description="Design the formation gains Kr, Kc of Theorem 1 for a scenario and certify "
        "them independently (LMI eigenvalues, closed-loop stability, true H-infinity norm).",
    )
    scenario_argument(synth, "the paper's scenario")
    synth.add_argument("--solver", choices=SOLVERS, default=None,
                       help=f"LMI backend (default: the scenario's synthesis.solver, '{DEFAULT_SOLVER}')")
    synth.add_argument("--gains", choices=("paper",), default=None,
                       help="evaluate the paper's published gains (Eqs. 25-26) instead of "
                       "synthesizing")
    json_argument(synth)
