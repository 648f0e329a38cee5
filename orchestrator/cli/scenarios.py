"""``uavform scenarios [show NAME]`` (the bundled scenarios) and ``uavform init NAME`` (an
editable copy of one, never overwriting a file)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uavform.orchestrator.cli.arguments import AddCommand, CommandParser, verbose_parent
from uavform.orchestrator.cli.exit_codes import EXIT_OK, InputError

__all__ = ["init_command", "register", "scenarios_command"]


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
    """Write ``NAME.toml`` here: the bundled ``--from`` scenario with its name set to NAME."""
    import re

    from uavform.orchestrator.scenario import MAX_NAME_LENGTH, ScenarioError, bundled_scenario

    name = args.name
    if not re.fullmatch(rf"[A-Za-z0-9_-][A-Za-z0-9._-]{{0,{MAX_NAME_LENGTH - 1}}}", name, re.ASCII):
        raise InputError(f"init: invalid scenario name {name!r} (1 to {MAX_NAME_LENGTH} characters: "
                         "ASCII letters, digits, '.', '_', '-'; not starting with '.')")
    try:
        source = bundled_scenario(args.source)
    except ScenarioError as exc:
        raise InputError(f"init --from: {exc}") from None
    target = Path(f"{name}.toml")
    text = source.read_text(encoding="utf-8")
    # The copy's name is NAME (its run directories are NAME-seed<seed>), the rest is verbatim.
    text, count = re.subn(r'^name = "[^"]*"', f'name = "{name}"', text, count=1, flags=re.M)
    if count == 0:
        text = f'name = "{name}"\n' + text
    try:
        with open(target, "x", encoding="utf-8") as fh:  # "x": never overwrite
            fh.write(text)
    except FileExistsError:
        raise InputError(f"init: {target} already exists (not overwritten)") from None
    except OSError as exc:
        raise InputError(f"init: cannot write {target}: {exc.strerror or exc}") from None
    print(f"wrote {target} (a copy of the bundled scenario {args.source!r}); "
          f"run it with: uavform run {target}")
    return EXIT_OK


def register(add: AddCommand) -> None:
    """``uavform scenarios [show NAME]`` and ``uavform init NAME [--from SCENARIO]``."""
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
        "(default: the paper's) with its name set to NAME. An existing file is never overwritten.",
    )
    init.add_argument("name", metavar="NAME", help="name of the new scenario (and of its file)")
    init.add_argument("--from", dest="source", default="paper", metavar="SCENARIO",
                      help="bundled scenario to copy (default: paper)")
