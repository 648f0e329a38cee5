"""Every snippet in README.md and docs/*.md, run as a reader would run it.

A snippet is a fenced block whose info string says what it is:

* ``python``: executed, the blocks of one file in order in one namespace (like a reader's
  session), in a working directory that holds ``mine.toml`` (``uavform init mine``) and a short
  run at ``results/paper-seed0``;
* ``sh``: every command (lines, and ``&&`` chains) is run in that directory and must exit 0.
  ``uavform ...`` runs in this process; ``python3 -m pip install -e SPEC`` is checked, not run
  (the extras of SPEC must exist; tests/test_wheel.py installs the package for real), and
  ``python3 -m pytest`` is this suite;
* ``toml``: a scenario, which must load (``load_scenario``);
* ``text``: output or a synopsis; a synopsis line ``uavform SUB [--opt ...]`` must name only
  options that ``uavform SUB --help`` lists.

A line ``<!-- snippet-test: DIRECTIVE -->`` right before a block adjusts how it runs, so that
long examples stay short here: ``replace "OLD" "NEW"`` (the text run), ``append-to paper`` (a
toml fragment appended to a bundled scenario) and ``exit 0,1`` (the allowed exit codes, e.g. a
shortened flight that cannot converge yet). Indented blocks are math, never commands: a test
checks that none of them looks like a command.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests import REPO

ROOT = REPO  # the checkout
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_FENCE = re.compile(r"^```(\w*)\s*$")
_DIRECTIVE = re.compile(r"^<!--\s*snippet-test:\s*(.*?)\s*-->\s*$")
_RUNNABLE = {"python", "sh", "toml", "text", "yaml"}
_COMMAND_LIKE = re.compile(r"^(uavform|python3?|pip|\$|cd|from|import)\b")


@dataclass
class Snippet:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    text: str
    directives: list[str] = field(default_factory=list)

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"

    def adjusted(self) -> str:
        """The text to run: the ``replace`` directives applied (each must match)."""
        text = self.text
        for d in self.directives:
            if d.startswith("replace "):
                old, new = shlex.split(d)[1:3]
                assert old in text, f"{self.where}: replace directive: {old!r} is not in the snippet"
                text = text.replace(old, new)
        return text

    def allowed_exits(self) -> set[int]:
        for d in self.directives:
            if d.startswith("exit "):
                return {int(c) for c in d.split(None, 1)[1].split(",")}
        return {0}


def snippets(path: Path) -> list[Snippet]:
    """The fenced blocks of one Markdown file, with their directives."""
    found: list[Snippet] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        directives = []
        j = i - 1
        while j >= 0 and (d := _DIRECTIVE.match(lines[j])):
            directives.insert(0, d.group(1))
            j -= 1
        end = i + 1
        while end < len(lines) and lines[end].strip() != "```":
            end += 1
        assert end < len(lines), f"{path.name}:{i + 1}: unclosed code fence"
        found.append(Snippet(path, i + 1, m.group(1), "\n".join(lines[i + 1:end]) + "\n", directives))
        i = end + 1
    return found


ALL = [s for p in DOCS for s in snippets(p)]


def _ids(items: list) -> list[str]:
    return [getattr(s, "where", str(s)) for s in items]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, short_run) -> Path:
    """A reader's working directory: ``mine.toml`` and a run at ``results/paper-seed0``."""
    from uavform.orchestrator.cli import main

    ws = tmp_path_factory.mktemp("reader")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ws)
        assert main(["init", "mine"]) == 0
    (ws / "results").mkdir()
    shutil.copytree(short_run.path, ws / "results" / "paper-seed0")
    return ws


def test_every_block_is_labelled() -> None:
    """Every fenced block says what it is, so that none escapes the checks below."""
    bad = [s.where for s in ALL if s.lang not in _RUNNABLE]
    assert not bad, f"fenced blocks without a known language ({sorted(_RUNNABLE)}): {bad}"
    assert any(s.lang == "python" for s in ALL) and any(s.lang == "sh" for s in ALL)


def test_indented_blocks_are_not_commands() -> None:
    """Commands and code go in fenced blocks (tested here); indented blocks are for math."""
    offenders = []
    for path in DOCS:
        in_fence = False
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if line.startswith("```"):
                in_fence = not in_fence
            elif not in_fence and line.startswith("    ") and _COMMAND_LIKE.match(line.strip()):
                offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not offenders, "untested commands in indented blocks:\n" + "\n".join(offenders)


_TEST_FILE = re.compile(r"(?<![\w/.-])(tests/[\w/*.-]+\.py)\b")


def test_named_test_files_exist() -> None:
    """Every test file that README.md and docs/*.md name (``tests/....py``, a glob included) is
    there: a test module that moves takes the docs along."""
    named = [(f"{path.relative_to(ROOT)}:{n}", name) for path in DOCS
             for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
             for name in _TEST_FILE.findall(line)]
    missing = [f"{where}: {name}" for where, name in named if not any(ROOT.glob(name))]
    assert len(named) >= 10, named  # the README's Development section and the docs name many
    assert not missing, "test files named in the docs that do not exist:\n" + "\n".join(missing)


_DOTTED = re.compile(r"\buavform(?:\.[A-Za-z_][A-Za-z0-9_]*)+")


def _resolves(name: str) -> bool:
    """Whether the dotted ``name`` is an importable module, or an attribute (or dataclass
    field) reached from one."""
    import dataclasses
    import importlib

    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            fields = {f.name for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) else set()
            if not hasattr(obj, attr) and attr not in fields:
                return False
            obj = getattr(obj, attr, None)
        return True
    return False


@pytest.mark.slow  # imports every module the docs name
def test_named_modules_and_objects_exist() -> None:
    """Every ``uavform.<module>[.<name>]`` that README.md, docs/*.md and the package's docstrings
    name resolves: a module that moves, or a function renamed, takes the references along."""
    sources = [*DOCS, *(p for folder in ("uavform", "plant", "controller", "comms", "orchestrator")
                        for p in (ROOT / folder).rglob("*.py"))]
    named = {(f"{path.relative_to(ROOT)}", name.rstrip(".")) for path in sources
             for name in _DOTTED.findall(path.read_text(encoding="utf-8"))}
    missing = sorted(f"{where}: {name}" for where, name in named if not _resolves(name))
    assert len(named) >= 50, len(named)
    assert not missing, "names that do not exist:\n" + "\n".join(missing)


@pytest.mark.slow  # the workspace holds the shared short flight
@pytest.mark.parametrize("path", [p for p in DOCS if any(s.lang == "python" for s in snippets(p))],
                         ids=lambda p: p.name)
def test_python_snippets_run(path: Path, workspace: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(workspace)
    namespace: dict = {"__name__": "__snippet__"}
    for s in snippets(path):
        if s.lang == "python":
            try:
                exec(compile(s.adjusted(), s.where, "exec"), namespace)  # noqa: S102 - the docs' own code
            except Exception as exc:
                pytest.fail(f"{s.where}: {type(exc).__name__}: {exc}")


def _check_pip(argv: list[str], where: str) -> None:
    spec = argv[-1]
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    m = re.fullmatch(r"\.(?:\[([\w,-]+)\])?", spec)
    assert m, f"{where}: pip installs {spec!r}: expected the checkout, '.' or '.[extra]'"
    extras = set(pyproject["project"].get("optional-dependencies", {}))
    for extra in filter(None, (m.group(1) or "").split(",")):
        assert extra in extras, f"{where}: extra {extra!r} is not in pyproject.toml ({sorted(extras)})"


def _commands(text: str) -> list[str]:
    out = []
    for line in text.splitlines():
        line = line.split(" #", 1)[0].strip()
        if line and not line.startswith("#"):
            out.extend(c.strip() for c in line.split("&&"))
    return out


@pytest.mark.slow  # the workspace holds the shared short flight
@pytest.mark.parametrize("snippet", [s for s in ALL if s.lang == "sh"], ids=_ids([s for s in ALL if s.lang == "sh"]))
def test_shell_snippets_run(snippet: Snippet, workspace: Path, cli, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(workspace)
    allowed = snippet.allowed_exits()
    for command in _commands(snippet.adjusted()):
        argv = shlex.split(command)
        if argv[:4] == ["python3", "-m", "pip", "install"]:
            _check_pip(argv, snippet.where)
        elif argv[:3] == ["python3", "-m", "pytest"]:
            continue  # this suite
        elif argv[0] == "uavform":
            code, out, err = cli(*argv[1:])
            assert code in allowed, f"{snippet.where}: `{command}` exited {code}: {err.strip()[-500:]}"
        else:
            proc = subprocess.run(["bash", "-c", command], cwd=workspace, capture_output=True, text=True,
                                  timeout=120, env={"PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin"})
            assert proc.returncode in allowed, f"{snippet.where}: `{command}` exited {proc.returncode}: {proc.stderr[-500:]}"


@pytest.mark.parametrize("snippet", [s for s in ALL if s.lang == "toml"], ids=_ids([s for s in ALL if s.lang == "toml"]))
def test_toml_snippets_load(snippet: Snippet, tmp_path: Path) -> None:
    from uavform.orchestrator.scenario import bundled_scenario, load_scenario

    text = snippet.adjusted()
    for d in snippet.directives:
        if d.startswith("append-to "):
            text = bundled_scenario(d.split()[1]).read_text(encoding="utf-8") + "\n" + text
    path = tmp_path / "snippet.toml"
    path.write_text(text, encoding="utf-8")
    load_scenario(path)  # raises ScenarioError naming the key if the docs are wrong


@pytest.mark.parametrize("snippet", [s for s in ALL if s.lang == "yaml"], ids=_ids([s for s in ALL if s.lang == "yaml"]))
def test_yaml_snippets_parse(snippet: Snippet) -> None:
    """A YAML block (a Dask configuration file) parses to a mapping."""
    import yaml

    assert isinstance(yaml.safe_load(snippet.adjusted()), dict), snippet.where


_SYNOPSIS = re.compile(r"^\s*uavform ([a-z-]+)\b(.*)$")
_OPTION = re.compile(r"(?<![\w-])(--?[a-zA-Z][\w-]*)")


def test_synopsis_options_exist(capsys: pytest.CaptureFixture[str]) -> None:
    """Each synopsis line ``uavform SUB [--opt ...]`` names only options ``uavform SUB --help``
    lists."""
    from uavform.orchestrator.cli import main

    checked = 0
    for s in ALL:
        if s.lang != "text":
            continue
        for line in s.text.splitlines():
            m = _SYNOPSIS.match(line.split(" #", 1)[0])
            if not m:
                continue
            capsys.readouterr()
            with pytest.raises(SystemExit) as stop:
                main([m.group(1), "--help"])
            helptext = capsys.readouterr().out
            assert stop.value.code == 0, f"{s.where}: `uavform {m.group(1)} --help` failed"
            for option in _OPTION.findall(m.group(2)):
                assert re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", helptext), \
                    f"{s.where}: `uavform {m.group(1)}` has no option {option}"
            checked += 1
    assert checked >= 5, f"expected the README's synopsis of the commands, found {checked} lines"
