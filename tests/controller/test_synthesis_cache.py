"""The synthesis cache: a hit is bit-identical to a fresh solve; a bad file is never trusted."""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from uavform.controller.certificate import certify
from uavform.controller.model import DesignWeights
from uavform.controller.synthesis import SynthesisResult, synthesize
from uavform.controller import synthesis_cache
from uavform.controller.synthesis_cache import MAX_FILE_BYTES, cached_synthesize, default_cache_dir

from .synthesis_memo import memo_dual_point, memo_synthesize


@pytest.fixture(autouse=True)
def _solve_each_problem_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cache's solve on a miss or a rejected entry (``synthesize`` as the cache module calls
    it) solved once per problem in this file (tests/controller/synthesis_memo.py: keyed on every
    argument): the tests below spoil the paper graph's entry a dozen times, and each rejection
    solved the same problem again for the same result. What they check is the cache: the entry
    ignored with its warning, the result that of a solve (``fresh``: synthesize called directly,
    never memoized, against the first real solve by the cache) and the file rewritten. Likewise
    Clarabel's dual point that each rewrite of the (casadi) entry solves for: once per program."""
    monkeypatch.setattr(synthesis_cache, "synthesize", memo_synthesize)
    monkeypatch.setattr(synthesis_cache, "dual_point", memo_dual_point)


def _same(a: SynthesisResult, b: SynthesisResult) -> None:
    assert a.Kr.tobytes() == b.Kr.tobytes() and a.Kc.tobytes() == b.Kc.tobytes()
    assert a.mu == b.mu and a.certificate == b.certificate
    assert (a.solver, a.status, a.iterations, a.fallback_reason) == (b.solver, b.status, b.iterations, b.fallback_reason)


@pytest.fixture(scope="module")
def fresh(paper_graph) -> SynthesisResult:
    return synthesize(paper_graph)


@pytest.fixture(scope="module")
def filled(tmp_path_factory: pytest.TempPathFactory, fresh: SynthesisResult, paper_graph) -> Path:
    """A cache directory with the entry of the paper's graph (written by a miss: the memo's
    real solve, which the spoiled entries' solves below share; this module-scoped fixture is set
    up before the autouse one patches the cache module)."""
    cache = tmp_path_factory.mktemp("filled")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(synthesis_cache, "synthesize", memo_synthesize)
        patch.setattr(synthesis_cache, "dual_point", memo_dual_point)
        _same(cached_synthesize(paper_graph, cache_dir=cache), fresh)
    return cache


@pytest.fixture
def cache(tmp_path: Path, filled: Path) -> Path:
    """A copy of ``filled`` for one test to spoil."""
    return Path(shutil.copytree(filled, tmp_path / "cache"))


def _entry(cache: Path) -> Path:
    (path,) = cache.glob("*.json")
    return path


def test_a_hit_is_bit_identical_to_a_fresh_solve(cache: Path, fresh: SynthesisResult,
                                                 caplog: pytest.LogCaptureFixture, paper_graph) -> None:
    with caplog.at_level(logging.INFO, logger="uavform.controller.synthesis_cache"):
        hit = cached_synthesize(paper_graph, cache_dir=cache)
    assert "synthesis cache hit" in caplog.text
    _same(hit, fresh)
    assert hit.certificate.passed and list(cache.iterdir()) == [_entry(cache)]  # no temporary left


def test_the_key_holds_what_synthesis_reads(cache: Path, caplog: pytest.LogCaptureFixture, paper_graph) -> None:
    weights = DesignWeights(np.diag([1.0, 1.0, 2.0, 2.0]), DesignWeights.default().D, DesignWeights.default().Dd)
    with caplog.at_level(logging.INFO, logger="uavform.controller.synthesis_cache"):
        other = cached_synthesize(paper_graph, weights, cache_dir=cache)
        cached_synthesize(paper_graph, solver="clarabel", cache_dir=cache)
    assert caplog.text.count("synthesis cache miss") == 2 and "hit" not in caplog.text
    assert len(list(cache.glob("*.json"))) == 3
    # the miss solved the problem of these weights (the memo's solve, keyed on them, is the one
    # the cache made: a solve of other weights, or of the paper's, would not be this object's bits)
    _same(other, memo_synthesize(paper_graph, weights))


@pytest.fixture
def spoil_and_check(cache: Path, fresh: SynthesisResult, caplog: pytest.LogCaptureFixture,
                    paper_graph) -> Callable[[bytes, str], None]:
    """``spoil_and_check(content, why)``: the entry of ``cache`` replaced by ``content`` is ignored
    with a warning naming ``why``, solved again (the same result as ``fresh``) and rewritten."""

    def check(content: bytes, why: str) -> None:
        path = _entry(cache)
        path.write_bytes(content)
        with caplog.at_level(logging.WARNING, logger="uavform.controller.synthesis_cache"):
            result = cached_synthesize(paper_graph, cache_dir=cache)
        assert f"ignoring {path}" in caplog.text and why in caplog.text
        _same(result, fresh)
        assert path.read_bytes() != content and json.loads(path.read_text())["solver"] == fresh.solver  # replaced

    return check


def _tampered(path: Path, **changes: object) -> bytes:
    data = json.loads(path.read_text())
    data.update(changes)
    return json.dumps(data).encode()


def test_an_oversized_file_is_not_read(spoil_and_check) -> None:
    spoil_and_check(b" " * (MAX_FILE_BYTES + 1), "larger than")


def test_garbage_is_solved_again(spoil_and_check) -> None:
    spoil_and_check(b"\xff not json", "not JSON")


def test_a_non_finite_entry_is_rejected(cache: Path, spoil_and_check) -> None:
    content = _entry(cache).read_text().replace('"x": [', '"x": [NaN, ', 1).encode()
    spoil_and_check(content, "non-finite")


def test_a_vector_of_the_wrong_length_is_rejected(cache: Path, spoil_and_check) -> None:
    x = json.loads(_entry(cache).read_text())["x"]
    spoil_and_check(_tampered(_entry(cache), x=x[:-1]), "27 finite floats")


def test_another_problems_entry_is_rejected(cache: Path, spoil_and_check) -> None:
    spoil_and_check(_tampered(_entry(cache), key={"format": 1}), "key differs")


def test_gains_that_fail_the_certificate_are_rejected(cache: Path, spoil_and_check) -> None:
    x = json.loads(_entry(cache).read_text())["x"]
    x[0] = 1.0  # mu far below the optimum: the LMI cannot hold
    spoil_and_check(_tampered(_entry(cache), x=x), "certificate fails")


def test_a_bad_solver_name_is_rejected(cache: Path, spoil_and_check) -> None:
    spoil_and_check(_tampered(_entry(cache), solver="auto"), "solver 'auto'")


def test_an_unwritable_cache_still_gives_the_result(tmp_path: Path, fresh: SynthesisResult,
                                                    caplog: pytest.LogCaptureFixture, paper_graph) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with caplog.at_level(logging.WARNING, logger="uavform.controller.synthesis_cache"):
        result = cached_synthesize(paper_graph, cache_dir=blocker / "synthesis")
    assert "cannot write" in caplog.text
    _same(result, fresh)


def test_bad_arguments_fail_before_the_cache(tmp_path: Path, paper_graph) -> None:
    with pytest.raises(ValueError, match="unknown solver 'ipopt'; allowed: auto, casadi, clarabel"):
        cached_synthesize(paper_graph, solver="ipopt", cache_dir=tmp_path)
    with pytest.raises(ValueError, match="max_gamma"):
        cached_synthesize(paper_graph, max_gamma=float("nan"), cache_dir=tmp_path)
    assert not list(tmp_path.iterdir())


def test_the_default_directory_follows_xdg_cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_cache_dir() == tmp_path / "uavform" / "synthesis"


def test_a_constrained_design_is_its_own_entry_and_comes_back_whole(tmp_path: Path, paper_graph,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """The constraints are part of the key; a hit returns the constrained point, its flag and a
    certificate that checked the constraints again; an entry whose flag is not a boolean is
    solved again. A Clarabel design is stored with Clarabel's own dual point (no second solve)."""
    from uavform.controller.constraints import DesignConstraints

    def solved_again(*args: object, **kwargs: object) -> None:
        raise AssertionError("Clarabel solved again for the dual point of its own design")

    monkeypatch.setattr(synthesis_cache, "dual_point", solved_again)

    constraints = DesignConstraints(max_frequency=20.0)
    first = cached_synthesize(paper_graph, solver="clarabel", constraints=constraints, cache_dir=tmp_path)
    assert first.constrained and first.certificate.constraints == constraints and first.certificate.passed
    files = list(tmp_path.glob("*.json"))
    hit = cached_synthesize(paper_graph, solver="clarabel", constraints=constraints, cache_dir=tmp_path)
    _same(hit, first)
    assert hit.constrained and list(tmp_path.glob("*.json")) == files
    free = cached_synthesize(paper_graph, solver="clarabel", cache_dir=tmp_path)
    assert not free.constrained and free.mu < first.mu and len(list(tmp_path.glob("*.json"))) == 2
    (entry,) = files
    data = json.loads(entry.read_text())
    data["constrained"] = "yes"
    entry.write_text(json.dumps(data))
    again = cached_synthesize(paper_graph, solver="clarabel", constraints=constraints, cache_dir=tmp_path)
    assert again.constrained and again.mu == first.mu


# -- an entry must prove its point optimal (issue 21): another certifying point, a changed mu --

def test_another_certifying_point_is_not_the_optimum(cache: Path, spoil_and_check, paper_graph) -> None:
    """A feasible, certified, but not optimal point (the design with a 10 rad/s disk, gamma 3.30:
    it satisfies the free problem's LMI too) in place of the entry: its certificate passes, the
    duality gap against the entry's dual point does not."""
    from uavform.controller.constraints import DesignConstraints
    from uavform.controller.lmi import Theorem1LMI

    other = synthesize(paper_graph, constraints=DesignConstraints(max_frequency=10.0), solver="clarabel")
    lmi = Theorem1LMI(paper_graph, DesignWeights.default())
    assert certify(lmi, other.point).passed and other.Kr[0, 2] != pytest.approx(-12.745, rel=0.1)
    x = lmi.join(other.mu, other.point.J, other.point.Yr, other.point.Yc).tolist()
    spoil_and_check(_tampered(_entry(cache), x=x), "not proven optimal: duality gap")


def test_a_doubled_mu_is_not_the_optimum(cache: Path, spoil_and_check) -> None:
    x = json.loads(_entry(cache).read_text())["x"]
    x[0] *= 2  # still certified (a larger mu only loosens the LMI); gamma 4.51 if trusted
    spoil_and_check(_tampered(_entry(cache), x=x), "not proven optimal: duality gap")


def test_a_dual_point_that_is_not_one_is_rejected(cache: Path, spoil_and_check) -> None:
    data = json.loads(_entry(cache).read_text())
    dual = data["dual"]
    spoil_and_check(_tampered(_entry(cache), dual=[[-v for v in z] for z in dual]), "not proven optimal")
    spoil_and_check(_tampered(_entry(cache), dual=dual[:-1]), "blocks")
    spoil_and_check(_tampered(_entry(cache), dual_margin=1.0), "dual_margin")


def test_the_cache_is_private(tmp_path: Path, fresh: SynthesisResult, paper_graph,
                              caplog: pytest.LogCaptureFixture) -> None:
    import os
    import stat

    cache = tmp_path / "open"
    cache.mkdir(mode=0o755)
    os.chmod(cache, 0o777)
    _same(cached_synthesize(paper_graph, cache_dir=cache), fresh)
    entry = _entry(cache)
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700 and stat.S_IMODE(entry.stat().st_mode) == 0o600
    os.chmod(entry, 0o666)  # writable by anyone: not trusted, solved again and written 0600
    with caplog.at_level(logging.WARNING, logger="uavform.controller.synthesis_cache"):
        _same(cached_synthesize(paper_graph, cache_dir=cache), fresh)
    assert "writable by others" in caplog.text and stat.S_IMODE(entry.stat().st_mode) == 0o600


@pytest.mark.parametrize("kind", ["symlink", "fifo", "directory"])
def test_an_entry_that_is_not_a_regular_file_is_not_read(cache: Path, fresh: SynthesisResult, paper_graph,
                                                         caplog: pytest.LogCaptureFixture, kind: str) -> None:
    import os

    path = _entry(cache)
    real = cache / "elsewhere.json"
    path.rename(real)
    if kind == "symlink":
        path.symlink_to(real)
    elif kind == "fifo":
        os.mkfifo(path)  # opened without O_NONBLOCK this would hang
    else:
        path.mkdir()
    with caplog.at_level(logging.WARNING, logger="uavform.controller.synthesis_cache"):
        _same(cached_synthesize(paper_graph, cache_dir=cache), fresh)
    assert f"ignoring {path}" in caplog.text


def test_the_order_the_edges_are_listed_in_is_not_in_the_key(paper_graph) -> None:
    """The synthesis reads the graph's matrices, so one graph listed in two orders (the bundled
    ring6 and its shorthand) has one entry; a changed weight or theta has its own."""
    from uavform.controller.graph import CommGraph
    from uavform.controller.synthesis_cache import synthesis_cache_key

    def key(graph: CommGraph) -> dict:
        return synthesis_cache_key(graph, DesignWeights.default(), solver="auto", max_gamma=None, eps=1e-6)

    edges = [(e.receiver, e.sender, e.weight) for e in paper_graph.edges]
    theta = list(paper_graph.theta)
    reversed_graph = CommGraph(paper_graph.n_uavs, edges[::-1], theta)
    assert [e.receiver for e in reversed_graph.edges] != [e.receiver for e in paper_graph.edges]
    np.testing.assert_array_equal(reversed_graph.L, paper_graph.L)
    assert key(reversed_graph) == key(paper_graph)
    heavier = CommGraph(paper_graph.n_uavs, [(*edges[0][:2], 2.0), *edges[1:]], theta)
    assert key(heavier) != key(paper_graph)
    assert key(CommGraph(paper_graph.n_uavs, edges, [1, 0, 0, 0, 0, 0])) != key(paper_graph)
