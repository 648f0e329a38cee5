"""Benchmark of the H-infinity synthesis (Theorem 1): time and peak memory per graph size and backend.

Run from the repository root::

    python benchmarks/synthesis.py [--sizes 6 20 50] [--backends casadi clarabel] [--repeat 3]
                                   [--timeout 300] [--graph tree|chain|formation]
                                   [--memory-limit MIB]

For every size N, backend and repetition, ``uavform.controller.synthesis.synthesize`` is run in a
fresh child process (this script with the hidden ``--child`` option), so that

* the peak resident set size (``ru_maxrss`` of the child's own ``RUSAGE_SELF``, MiB) belongs
  to that case alone; the child also reports its RSS after the imports, before the call
  ("base"), so the cost of the synthesis itself is the difference;
* a case that runs longer than ``--timeout`` seconds is killed and reported as ``timeout``
  (its peak RSS is then the last value read from ``/proc/<pid>/status``, shown as ``>=``);
* a case that raises is reported with its one-line error and the time until it raised,
  and a child that dies (for instance on an allocation failure under ``--memory-limit``)
  with its signal and the last line it wrote to stderr.

The synthesis is deterministic (no random numbers anywhere), so after a case times out or
fails its remaining repetitions are skipped: they would only fail the same way, slowly.

Graphs: N = 6 is always the paper's graph (Section 4, ``uavform.controller.graph.paper_graph()``:
edges 1<-2, 2<-1, 3<-1, 4<-1, 5<-2, 6<-2, UAVs 1 and 2 leader-informed, as in
``uavform/scenarios/paper.toml``). Other sizes use
``uavform.controller.graph.formation_graph(N)`` by default (the paper's structure replicated: groups
of 3, every group head leader-informed, heads exchanging states), or ``tree_graph(N)`` (a
binary tree, UAV 1 leader-informed) with ``--graph tree``, ``chain_graph(N)`` with
``--graph chain``.

Chain graphs are a poor benchmark: on a directed chain the LMI's optimum is degenerate (mu
approaches its infimum only as the gains grow without bound), so the solvers end on a
tolerance or an iteration limit and the figures measure that, not a well-posed solve. Trees
with one leader-informed root suffer the same way with depth, only more slowly: the bound
grows by orders of magnitude from N = 7 to N = 10 (see docs/synthesis.md, "Graph structure
matters"), so at N = 20 and 50 a tree measures how fast each backend gives up (casadi: no
gains with gamma below its search bound; Clarabel: a numerical error) rather than a solve.
The default formation graph keeps the problem well conditioned at every N.

Timing: "median" and "min" are wall-clock times (s) of the ``synthesize`` call alone, taken
in the child around the call (imports and process start-up excluded); "seconds" is the
median of ``SynthesisResult.seconds`` (LMI build + solve + certificate, measured inside
``synthesize``). BLAS threading is left as the environment sets it; the thread pools that
threadpoolctl sees are printed at the top so that the figures can be interpreted.

``--memory-limit`` caps each child's address space (``RLIMIT_AS``); it keeps a case that
would need more memory than the machine has from swapping or from waking the OOM killer,
which could hit other processes. The default is 60 % of the memory available when the
benchmark starts; 0 removes the cap.

The table is followed by the ratio of casadi's to clarabel's median time per N (where both
finished) and by the two targets of the issue, each with PASS, FAIL or NOT RUN:
"paper case (N=6) with casadi under 1 s" (median wall time) and "N=50 under 60 s with at least
one backend" (median wall time, certified result).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

#: Prefix of the one line of JSON a child writes to stdout (solvers may print too).
RESULT_TAG = "@@synthesis-benchmark@@ "

BACKENDS = ("casadi", "clarabel", "auto")
POLL_SECONDS = 0.05


# --------------------------------------------------------------------------------------------
# Child: one synthesis, one line of JSON
# --------------------------------------------------------------------------------------------


def _maxrss_mib() -> float:
    """Peak RSS of this process in MiB (ru_maxrss is KiB on Linux, bytes on macOS)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if sys.platform == "darwin" else rss / 1024.0


def _graph(n_uavs: int, kind: str):
    from uavform.controller import graph

    paper = graph.paper_graph()
    if n_uavs == paper.n_uavs:
        return paper
    return getattr(graph, f"{kind}_graph")(n_uavs)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def run_child(n_uavs: int, backend: str, kind: str, memory_limit_mib: int, max_frequency: float | None = None) -> int:
    """Run one synthesis and print its figures as one tagged line of JSON."""
    if memory_limit_mib > 0:
        limit = memory_limit_mib * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    out: dict = {"ok": False}
    start = None
    try:
        from uavform.controller.constraints import DesignConstraints
        from uavform.controller.synthesis import synthesize

        graph = _graph(n_uavs, kind)
        out["base_rss_mib"] = _maxrss_mib()
        start = time.perf_counter()
        constraints = None if max_frequency is None else DesignConstraints(max_frequency=max_frequency)
        result = synthesize(graph, solver=backend, constraints=constraints)
        wall = time.perf_counter() - start
        out.update(
            ok=True,
            wall=wall,
            seconds=result.seconds,
            mu=result.mu,
            gamma=result.gamma,
            passed=bool(result.certificate.passed),
            certificate=result.certificate.as_dict(),
            solver=result.solver,
            status=result.status,
            iterations=result.iterations,
            fallback_reason=result.fallback_reason,
            constrained=result.constrained,
        )
    except MemoryError as exc:
        out["error"] = f"out of memory ({_one_line(exc)})"
    except Exception as exc:  # noqa: BLE001 - every failure is a result of the benchmark
        out["error"] = _one_line(exc)
    if not out["ok"] and start is not None:
        out["error"] += f" (after {time.perf_counter() - start:.1f} s)"
    out["peak_rss_mib"] = _maxrss_mib()
    print(RESULT_TAG + json.dumps(out), flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# Parent: spawn, watch, kill, collect
# --------------------------------------------------------------------------------------------


@dataclass
class Run:
    """One (N, backend, repetition): either a result dict from the child or a failure."""

    ok: bool
    data: dict = field(default_factory=dict)
    error: str | None = None  # "timeout", or a one-line error
    peak_rss_mib: float | None = None
    rss_is_lower_bound: bool = False


def _vm_hwm_mib(pid: int) -> float | None:
    """Peak RSS of a running process from /proc (Linux), MiB; None when unavailable."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def run_case(n_uavs: int, backend: str, kind: str, timeout: float, memory_limit_mib: int,
             max_frequency: float | None = None) -> Run:
    """One child process; kill it after ``timeout`` seconds."""
    cmd = [
        sys.executable, str(Path(__file__).resolve()), "--child",
        "--sizes", str(n_uavs), "--backends", backend, "--graph", kind,
        "--memory-limit", str(memory_limit_mib),
        *(["--max-frequency", repr(max_frequency)] if max_frequency is not None else []),
    ]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, text=True)
        start = time.monotonic()
        hwm = None
        timed_out = False
        try:
            while True:
                try:
                    proc.wait(timeout=POLL_SECONDS)
                    break
                except subprocess.TimeoutExpired:
                    hwm = _vm_hwm_mib(proc.pid) or hwm
                    if time.monotonic() - start > timeout:
                        timed_out = True
                        proc.kill()
                        proc.wait()
                        break
        finally:
            if proc.poll() is None:  # interrupted (Ctrl-C): do not leave the child behind
                proc.kill()
                proc.wait()
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if timed_out:
        return Run(False, error=f"timeout (> {timeout:g} s)", peak_rss_mib=hwm, rss_is_lower_bound=True)
    for line in reversed(stdout.splitlines()):
        if line.startswith(RESULT_TAG):
            data = json.loads(line[len(RESULT_TAG):])
            return Run(bool(data.get("ok")), data, data.get("error"), data.get("peak_rss_mib"))
    rc = proc.returncode
    if rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = f"signal {-rc}"
        reason = f"child killed by {name}"
        if -rc in (signal.SIGKILL, signal.SIGABRT, signal.SIGSEGV):
            reason += " (out of memory?)"
    else:
        reason = f"child exited with code {rc} and no result"
    tail = _last_line(stderr)
    return Run(False, error=f"{reason}: {tail}" if tail else reason, peak_rss_mib=hwm,
               rss_is_lower_bound=True)


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


@dataclass
class Case:
    """All repetitions of one (N, backend)."""

    n_uavs: int
    graph: str
    backend: str
    rows: int
    runs: list[Run]
    planned: int

    @property
    def ok_runs(self) -> list[Run]:
        return [r for r in self.runs if r.ok]

    @property
    def finished(self) -> bool:
        """Every repetition returned certified gains."""
        return bool(self.runs) and all(r.ok and r.data.get("passed") for r in self.runs)

    def median(self, key: str = "wall") -> float | None:
        values = [r.data[key] for r in self.ok_runs]
        return statistics.median(values) if values else None

    def minimum(self, key: str = "wall") -> float | None:
        values = [r.data[key] for r in self.ok_runs]
        return min(values) if values else None

    def peak_rss(self) -> str:
        values = [(r.peak_rss_mib, r.rss_is_lower_bound) for r in self.runs if r.peak_rss_mib is not None]
        if not values:
            return "?"
        rss, lower = max(values)
        return f"{'>=' if lower else ''}{rss:.0f}"

    def base_rss(self) -> str:
        values = [r.data["base_rss_mib"] for r in self.runs if "base_rss_mib" in r.data]
        return f"{max(values):.0f}" if values else "?"

    def status(self) -> str:
        failures = [r for r in self.runs if not r.ok]
        if failures:
            done = f" [{len(self.ok_runs)}/{self.planned} ok]" if len(self.ok_runs) or self.planned > 1 else ""
            return f"{failures[0].error}{done}"
        statuses = sorted({r.data["status"] for r in self.runs})
        text = "/".join(statuses)
        solvers = sorted({r.data["solver"] for r in self.runs})
        if self.backend == "auto" or solvers != [self.backend]:
            text += f" (via {'/'.join(solvers)})"
        iters = sorted({r.data["iterations"] for r in self.runs})
        text += f", {'/'.join(str(i) for i in iters)} it"
        if len(self.runs) < self.planned:
            text += f" [{len(self.runs)}/{self.planned} run]"
        return text


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def print_table(cases: list[Case]) -> None:
    header = ["N", "rows", "graph", "backend", "median s", "min s", "seconds", "peak MiB",
              "base MiB", "mu", "cert", "status"]
    body = []
    for c in cases:
        first = c.ok_runs[0].data if c.ok_runs else {}
        cert = "-" if not c.ok_runs else ("yes" if all(r.data.get("passed") for r in c.ok_runs) else "NO")
        body.append([
            str(c.n_uavs), str(c.rows), c.graph, c.backend,
            _fmt(c.median(), ".3f"), _fmt(c.minimum(), ".3f"), _fmt(c.median("seconds"), ".3f"),
            c.peak_rss(), c.base_rss(), _fmt(first.get("mu"), ".6g"), cert, c.status(),
        ])
    widths = [max(len(row[k]) for row in [header, *body]) for k in range(len(header) - 1)]
    right = {0, 1, 4, 5, 6, 7, 8, 9}

    def line(row: list[str]) -> str:
        cells = [row[k].rjust(w) if k in right else row[k].ljust(w) for k, w in enumerate(widths)]
        return "  ".join([*cells, row[-1]])

    print(line(header))
    print("  ".join("-" * w for w in widths) + "  " + "-" * len(header[-1]))
    for row in body:
        print(line(row))


def print_ratios(cases: list[Case]) -> None:
    print("\ncasadi / clarabel median wall time:")
    by_key = {(c.n_uavs, c.backend): c for c in cases}
    any_ratio = False
    for n_uavs in sorted({c.n_uavs for c in cases}):
        ca, cl = by_key.get((n_uavs, "casadi")), by_key.get((n_uavs, "clarabel"))
        if ca is None or cl is None:
            continue
        if ca.finished and cl.finished:
            ratio = ca.median() / cl.median()
            print(f"  N = {n_uavs:3d}: {ca.median():.3f} s / {cl.median():.3f} s = {ratio:.2f}")
        else:
            missing = ", ".join(c.backend for c in (ca, cl) if not c.finished)
            print(f"  N = {n_uavs:3d}: - ({missing} did not finish)")
        any_ratio = True
    if not any_ratio:
        print("  - (needs both casadi and clarabel for the same N)")


def print_targets(cases: list[Case]) -> None:
    print("\nTargets:")
    paper = [c for c in cases if c.n_uavs == 6 and c.backend == "casadi"]
    label = "paper case (N=6) with casadi under 1 s"
    if not paper:
        print(f"  NOT RUN  {label} (needs --sizes 6 and --backends casadi)")
    else:
        c = paper[0]
        ok = c.finished and c.median() < 1.0
        detail = f"median {c.median():.3f} s" if c.finished else c.status()
        print(f"  {'PASS' if ok else 'FAIL'}     {label}: {detail}")
    big = [c for c in cases if c.n_uavs == 50]
    label = "N=50 under 60 s with at least one backend"
    if not big:
        print(f"  NOT RUN  {label} (needs --sizes 50)")
    else:
        ok = any(c.finished and c.median() < 60.0 for c in big)
        detail = "; ".join(
            f"{c.backend} {c.median():.3f} s" if c.finished else f"{c.backend} {c.status()}" for c in big
        )
        print(f"  {'PASS' if ok else 'FAIL'}     {label}: {detail}")


def _mem_available_mib() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) // 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def print_environment(memory_limit_mib: int) -> None:
    import numpy  # noqa: F401 - load the BLAS libraries the children will use
    import scipy.linalg  # noqa: F401
    import threadpoolctl

    import uavform.controller.synthesis  # noqa: F401 - loads casadi as the children do

    versions = []
    for pkg in ("numpy", "scipy", "casadi", "clarabel", "threadpoolctl"):
        try:
            versions.append(f"{pkg} {metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{pkg} ?")
    print(f"Python {platform.python_version()} on {platform.platform()}, {os.cpu_count()} CPUs")
    print(", ".join(versions))
    env = ", ".join(f"{k}={os.environ.get(k, 'unset')}" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"))
    print(f"threading environment: {env}")
    print("threadpoolctl.threadpool_info():")
    for pool in threadpoolctl.threadpool_info():
        print(f"  {pool.get('internal_api')}: num_threads={pool.get('num_threads')} "
              f"({pool.get('prefix')} {pool.get('version')}, {pool.get('threading_layer', '?')})")
    limit = f"{memory_limit_mib} MiB address space per child (RLIMIT_AS)" if memory_limit_mib > 0 else "none"
    print(f"memory limit: {limit}")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Time and peak memory of Theorem 1's synthesis per graph size and backend "
        "(each case in a fresh child process).",
    )
    parser.add_argument("--sizes", type=int, nargs="+", default=[6, 20, 50],
                        help="numbers of UAVs N; N = 6 is the paper's graph (default: 6 20 50)")
    parser.add_argument("--backends", nargs="+", choices=BACKENDS, default=["casadi", "clarabel"],
                        help="solvers to pass to synthesize (default: casadi clarabel)")
    parser.add_argument("--repeat", type=int, default=3, help="repetitions per case (default: 3)")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="seconds after which a case is killed and reported as timeout (default: 300)")
    parser.add_argument("--graph", choices=("tree", "chain", "formation"), default="formation",
                        help="generated graph for N != 6: formation (groups of 3 with "
                        "leader-informed heads, the default), tree (binary tree) or chain")
    parser.add_argument("--memory-limit", type=int, default=None, metavar="MIB",
                        help="address-space cap per child in MiB; 0: none "
                        "(default: 60%% of the memory available at start)")
    parser.add_argument("--max-frequency", type=float, default=None, metavar="R",
                        help="design constraint |lambda| <= R rad/s (uavform.controller.constraints); default none")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    if args.timeout <= 0:
        parser.error("--timeout must be > 0")
    if any(n < 1 for n in args.sizes):
        parser.error("--sizes must be positive integers")
    if args.memory_limit is None:
        available = _mem_available_mib()
        args.memory_limit = int(0.6 * available) if available else 0
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.child:
        return run_child(args.sizes[0], args.backends[0], args.graph, args.memory_limit, args.max_frequency)

    print_environment(args.memory_limit)
    from uavform.controller.graph import paper_graph
    from uavform.controller.model import DesignWeights

    n = DesignWeights.default().n
    paper_n_uavs = paper_graph().n_uavs
    print(f"\nsizes {args.sizes}, backends {args.backends}, {args.repeat} repetition(s), "
          f"timeout {args.timeout:g} s, generated graph: {args.graph}\n", flush=True)
    cases: list[Case] = []
    for n_uavs in args.sizes:
        graph = "paper" if n_uavs == paper_n_uavs else args.graph
        for backend in args.backends:
            case = Case(n_uavs, graph, backend, 5 * n * n_uavs, [], args.repeat)
            for rep in range(args.repeat):
                run = run_case(n_uavs, backend, args.graph, args.timeout, args.memory_limit, args.max_frequency)
                case.runs.append(run)
                what = (f"{run.data['wall']:.3f} s, {run.peak_rss_mib:.0f} MiB" if run.ok else run.error)
                print(f"  N={n_uavs} {backend} #{rep + 1}: {what}", flush=True)
                if not run.ok:
                    if rep + 1 < args.repeat:
                        print(f"  N={n_uavs} {backend}: skipping the remaining repetitions "
                              "(deterministic: they would fail the same way)", flush=True)
                    break
            cases.append(case)
    print()
    print_table(cases)
    print_ratios(cases)
    print_targets(cases)
    return 0


if __name__ == "__main__":
    sys.exit(main())
