"""Every ``uavform`` command line written in README.md and docs/ agrees with the parser: a
synopsis (``uavform CMD`` followed by ``[`` or an upper-case placeholder such as SCENARIO, with
at least one ``[--option]``) lists every option of CMD's ``--help`` but ``-h`` and ``-v``, and any mention, a
synopsis or an example, names only options CMD has, with the choices it offers
(``--solver auto|casadi|clarabel``)."""

from __future__ import annotations

import argparse
import re

import pytest

from tests import REPO
from uavform.orchestrator.cli.parser import build_parser

DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
#: Options every command has, left out of the synopses.
COMMON = {"-h", "--help", "-v", "--verbose"}
MENTION = re.compile(r"uavform ([a-z][a-z-]*)((?: [^`#\n]*)?)")


def commands() -> dict[str, argparse.ArgumentParser]:
    """The subcommands' parsers by name."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))  # noqa: SLF001
    return dict(sub.choices)


def options(parser: argparse.ArgumentParser, *, hidden: bool = True) -> dict[str, tuple[str, ...] | None]:
    """Each option string of ``parser`` and its choices (None: free); ``hidden``: also those
    that ``--help`` does not show (an alias kept for scripts, ``--csv``)."""
    found: dict[str, tuple[str, ...] | None] = {}
    for action in parser._actions:  # noqa: SLF001
        if not hidden and action.help == argparse.SUPPRESS:
            continue
        for name in action.option_strings:
            found[name] = tuple(map(str, action.choices)) if action.choices else None
    return found


def mentions() -> list[tuple[str, str, str, bool]]:
    """``(where, command, rest, synopsis)`` of every ``uavform CMD ...`` in the docs: a line of a
    code block (with its indented continuation lines) or an inline code span."""
    found = []
    for path in DOCS:
        lines = path.read_text(encoding="utf-8").splitlines()
        in_block = False
        for k, line in enumerate(lines):
            if line.lstrip().startswith("```"):
                in_block = not in_block
                continue
            where = f"{path.relative_to(REPO)}:{k + 1}"
            if in_block:
                text = line.strip()
                if not text.startswith("uavform "):
                    continue
                j = k + 1
                while j < len(lines) and lines[j].startswith(" ") and lines[j].strip().startswith("["):
                    text += " " + lines[j].strip()
                    j += 1
                spans = [text]
            else:
                spans = [s for s in re.findall(r"`([^`]*)`", line) if s.startswith("uavform ")]
            for span in spans:
                m = MENTION.match(span)
                if m:
                    rest = m.group(2).split("  #")[0].split(" # ")[0]
                    first = rest.split()[0] if rest.split() else ""
                    synopsis = bool(first) and (first.startswith("[") or first.isupper()) and "[--" in rest
                    found.append((where, m.group(1), rest, synopsis))
    return found


def test_the_docs_write_command_lines() -> None:
    seen = {c for _, c, _, synopsis in mentions() if synopsis}
    assert {"run", "sweep", "synthesize", "analyze", "compare", "runs", "margin", "attenuation"} <= seen


@pytest.mark.parametrize("where, command, rest, synopsis", mentions(), ids=lambda v: v if isinstance(v, str) and
                         ":" in v else "")
def test_a_command_line_matches_its_help(where: str, command: str, rest: str, synopsis: bool) -> None:
    parsers = commands()
    if command not in parsers:  # e.g. "uavform is ..." in prose: not a command
        assert not synopsis, f"{where}: `uavform {command}` is not a command ({', '.join(parsers)})"
        return
    known = options(parsers[command])
    written = re.findall(r"(?<![\w-])(--?[a-zA-Z][\w-]*)(?:[ =]([^\s\]\[]+))?", rest)
    for name, value in written:
        assert name in known, f"{where}: `uavform {command}` has no option {name} (it has: {', '.join(sorted(known))})"
        choices = known[name]
        if choices and value and "|" in value:
            assert set(value.split("|")) == set(choices), \
                f"{where}: {name} {value}: the parser's choices are {'|'.join(choices)}"
    if synopsis:
        missing = sorted(set(options(parsers[command], hidden=False)) - COMMON - {n for n, _ in written})
        # an option with a short and a long form is listed once, by either
        missing = [m for m in missing if not any(m in a.option_strings and set(a.option_strings) & {n for n, _ in written}
                                                 for a in parsers[command]._actions)]  # noqa: SLF001
        assert not missing, f"{where}: the synopsis of `uavform {command}` lacks {', '.join(missing)}"
