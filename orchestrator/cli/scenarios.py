"""``uavform scenarios [show NAME]`` (the bundled scenarios) and ``uavform init NAME`` (an
editable copy of one, or a new formation in the shorthand ``graph.topology`` and
``formation.shape``; validated first, never overwriting a file)."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from uavform.orchestrator.cli.arguments import AddCommand, CommandParser, verbose_parent
from uavform.orchestrator.cli.exit_codes import EXIT_OK, InputError

__all__ = ["TOPOLOGY_NAMES", "init_command", "register", "scenarios_command", "shorthand_text"]

#: The values of ``--topology`` as ``--help`` lists them: ``uavform.controller.graph.TOPOLOGIES``,
#: written here so that ``--help`` imports no numpy (a test checks that they agree); the
#: scenario's validation checks the value (as formation.shape's, of ``--shape``).
TOPOLOGY_NAMES = ("ring", "bidirectional-ring", "chain", "complete", "star", "paper")


def scenarios_command(args: argparse.Namespace) -> int:
    """The bundled scenarios (name and description), or with ``show NAME`` one file as it is."""
    import tomllib

    from uavform.orchestrator.scenario import bundled_scenario, bundled_scenarios

    if args.action == "show":
        sys.stdout.write(bundled_scenario(args.name).read_text(encoding="utf-8"))
        return EXIT_OK
    found = bundled_scenarios()
    width = max((len(name) for name in found), default=0)
    for name, path in found.items():
        try:
            description = str(tomllib.loads(path.read_text(encoding="utf-8")).get("description", ""))
        except (OSError, ValueError) as exc:
            description = f"(unreadable: {exc})"
        print(f"{name:<{width}}  {description}".rstrip())
    return EXIT_OK


def init_command(args: argparse.Namespace) -> int:
    """Write ``NAME.toml`` here: the bundled ``--from`` scenario with its name set to NAME, or
    with ``--uavs``, ``--topology`` and ``--shape`` a scenario in the formation shorthand
    (:func:`shorthand_text`); validated before it is written, never overwriting a file."""
    from uavform.orchestrator.scenario import MAX_NAME_LENGTH, ScenarioError, bundled_scenario, scenario_from_text

    name = args.name
    if not re.fullmatch(rf"[A-Za-z0-9_-][A-Za-z0-9._-]{{0,{MAX_NAME_LENGTH - 1}}}", name, re.ASCII):
        raise InputError(f"init: invalid scenario name {name!r} (1 to {MAX_NAME_LENGTH} characters: "
                         "ASCII letters, digits, '.', '_', '-'; not starting with '.')")
    shorthand = {"--uavs": args.uavs, "--topology": args.topology, "--shape": args.shape}
    given = [option for option, value in shorthand.items() if value is not None]
    if given and len(given) < len(shorthand):
        missing = ", ".join(option for option in shorthand if option not in given)
        raise InputError(f"init: --uavs, --topology and --shape go together ({', '.join(given)} without {missing})")
    if args.spacing is not None and not given:
        raise InputError("init: --spacing needs --uavs, --topology and --shape")
    try:
        source = bundled_scenario(args.source)
    except ScenarioError as exc:
        raise InputError(f"init --from: {exc}") from None
    target = Path(f"{name}.toml")
    text = source.read_text(encoding="utf-8")
    if given:
        text = shorthand_text(name, args.source, text, args.uavs, args.topology, args.shape, args.spacing)
        what = f"{args.uavs} UAVs, {args.topology} graph, {args.shape} formation, from the bundled {args.source!r}"
    else:
        # The copy's name is NAME (its run directories are NAME-seed<seed>), the rest is verbatim.
        text, count = re.subn(r'^name = "[^"]*"', f'name = "{name}"', text, count=1, flags=re.MULTILINE)
        if count == 0:
            text = f'name = "{name}"\n' + text
        what = f"a copy of the bundled scenario {args.source!r}"
    try:
        scenario_from_text(text, target)
    except ScenarioError as exc:
        raise InputError(f"init: {exc} (nothing written)") from None
    created = False
    try:
        with open(target, "x", encoding="utf-8") as fh:  # "x": never overwrite
            created = True
            fh.write(text)
    except FileExistsError:
        raise InputError(f"init: {target} already exists (not overwritten)") from None
    except BaseException as exc:  # a full disk or an interrupt: no half-written scenario is left
        if created:
            target.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise InputError(f"init: cannot write {target}: {exc.strerror or exc}") from None
        raise
    print(f"wrote {target} ({what}); run it with: uavform run {target}")
    return EXIT_OK


#: A table header line of a bundled scenario (``[run]``, ``[[leaders]]``), with its table's name.
_HEADER = re.compile(r"^\[\[?\s*([A-Za-z0-9_.-]+)\s*\]\]?", re.MULTILINE)


def _tables(text: str) -> list[tuple[str, str]]:
    """``(table name, text)`` of each part of a scenario file from one header to the next; ""
    for the top-level keys before the first header."""
    heads = [(m.start(), m.group(1)) for m in _HEADER.finditer(text)]
    starts = [0, *(start for start, _ in heads)]
    names = ["", *(table for _, table in heads)]
    return [(table, text[start:end]) for table, start, end in zip(names, starts, [*starts[1:], len(text)], strict=True)]


def shorthand_text(name: str, source: str, source_text: str, uavs: int, topology: str, shape: str,
                   spacing: float | None) -> str:
    """The TOML of the scenario NAME in the formation shorthand: ``[graph]`` with ``uavs`` and
    ``topology``, ``[formation]`` with ``shape`` and ``spacing`` (m; None: the default) for one
    group, and every other table of the bundled scenario ``source`` (``source_text``) as it is,
    with its first leader only. Not validated here (:func:`init_command` validates it)."""
    import json
    import tomllib

    from uavform.controller.formation_shapes import DEFAULT_SPACING

    spacing = DEFAULT_SPACING if spacing is None else spacing
    base = tomllib.loads(source_text)
    formation = base.get("formation")
    dimension = formation.get("dimension", 2) if isinstance(formation, dict) else 2
    kept, leaders = [], 0
    for table, part in _tables(source_text):
        if table in ("", "graph", "formation") or table.startswith(("graph.", "formation.")):
            continue
        leaders += table == "leaders"
        if table == "leaders" and leaders > 1:
            continue
        kept.append(part)
    options = f"--from {source} --uavs {uavs} --topology {topology} --shape {shape} --spacing {spacing!r}"
    return (
        f"# uavform init {name} {options}\n"
        f"# {uavs} UAVs in one group: the graph and the offsets are the shorthand graph.topology and\n"
        f"# formation.shape, expanded as docs/scenario.md (\"Formation shorthand\") defines; every other\n"
        f"# table is that of the bundled scenario {json.dumps(source)}, with its first leader only.\n\n"
        f"name = {json.dumps(name)}\n"
        f"description = {json.dumps(f'{uavs} UAVs, {topology} graph, {shape} {spacing:g} m apart (from {source})')}\n"
        f"seed = {int(base.get('seed', 0))}\n\n"
        f"[graph]\n"
        f"uavs = {uavs}\n"
        f"topology = {json.dumps(topology)}  # edges and theta: docs/scenario.md; add theta = [...] to choose\n\n"
        f"[formation]\n"
        f"dimension = {dimension}\n"
        f"shape = {json.dumps(shape)}\n"
        f"spacing = {spacing!r}  # m between neighbouring UAVs\n\n"
        + "".join(kept)
    )


def register(add: AddCommand) -> None:
    """``uavform scenarios [show NAME]`` and ``uavform init NAME [--from SCENARIO] [--uavs N
    --topology T --shape S [--spacing M]]``."""
    from uavform.controller.formation_shapes import DEFAULT_SPACING, SHAPES  # math only, no numpy

    scen = add(
        "scenarios", scenarios_command, help="list the bundled scenarios, or print one (scenarios show NAME)",
        description="List the scenario files bundled with uavform (name and description), or "
        "print one with 'scenarios show NAME'. A bundled name can be given wherever a scenario "
        "file is expected; 'uavform init' makes an editable copy.",
    )
    actions = scen.add_subparsers(dest="action", metavar="ACTION", parser_class=CommandParser)
    show = actions.add_parser("show", parents=[verbose_parent()], help="print a bundled scenario file",
                              description="Print the bundled scenario file NAME.")
    show.add_argument("name", metavar="NAME", help="bundled scenario name (see 'uavform scenarios')")
    init = add(
        "init", init_command, help="write an editable copy NAME.toml of a bundled scenario here",
        description="Write NAME.toml into the current directory: a copy of a bundled scenario "
        "(default: the paper's) with its name set to NAME; with --uavs, --topology and --shape, "
        "that scenario's other tables and first leader with N UAVs in one group, written in the "
        "formation shorthand graph.topology and formation.shape (docs/scenario.md). The file is "
        "validated first; an existing file is never overwritten.",
    )
    init.add_argument("name", metavar="NAME", help="name of the new scenario (and of its file)")
    init.add_argument("--from", dest="source", default="paper", metavar="SCENARIO",
                      help="bundled scenario to copy (default: paper)")
    init.add_argument("--uavs", type=int, default=None, metavar="N", help="number of UAVs (graph.uavs)")
    init.add_argument("--topology", default=None, metavar="T",
                      help="graph.topology: " + ", ".join(TOPOLOGY_NAMES))
    init.add_argument("--shape", default=None, metavar="S", help="formation.shape: " + ", ".join(SHAPES))
    init.add_argument("--spacing", type=float, default=None, metavar="M",
                      help=f"formation.spacing, m between neighbouring UAVs (default: {DEFAULT_SPACING:g})")
