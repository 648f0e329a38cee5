"""Scenario files: the bundled ones, reading one safely, and loading it (read, override, validate)."""

from __future__ import annotations

import logging
import os
import stat
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from uavform.orchestrator.scenario.bounds import MAX_FILE_BYTES
from uavform.orchestrator.scenario.errors import ScenarioError, first_line
from uavform.orchestrator.scenario.model import Scenario
from uavform.orchestrator.scenario.overrides import apply_override
from uavform.orchestrator.scenario.validation import ValidationMemo, validate

logger = logging.getLogger(__name__)


def _bundled_dir() -> Path:
    # Package data of ``uavform`` (uavform/scenarios/ in the repository and in the wheel), read
    # through importlib.resources; uavform is a regular package installed as files, so the
    # traversable is a real directory (a scenario's path is reported in errors and run.json).
    return Path(str(resources.files("uavform").joinpath("scenarios")))


#: Folder of the scenario files bundled with uavform (``uavform scenarios`` lists them).
BUNDLED_DIR: Path = _bundled_dir()
#: The paper's scenario (Section 4), bundled as ``uavform/scenarios/paper.toml``.
PAPER_SCENARIO: Path = BUNDLED_DIR / "paper.toml"


def bundled_scenarios() -> dict[str, Path]:
    """The bundled scenario files by name (the file's stem), sorted by name."""
    if not BUNDLED_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(BUNDLED_DIR.glob("*.toml")) if p.is_file()}


def bundled_scenario(name: str) -> Path:
    """The bundled scenario file called ``name``; ScenarioError (one line) if there is none."""
    found = bundled_scenarios()
    if name not in found:
        known = ", ".join(found) or "none"
        raise ScenarioError(f"unknown scenario {name!r} (bundled scenarios: {known})")
    return found[name]


def resolve_scenario(arg: str | Path | None) -> Path | None:
    """A scenario argument as a file: None stays None (the paper's), an existing path is itself,
    else the name of a bundled scenario (``paper3d``) is that file; anything else is returned as a
    path, so that loading it reports the missing file."""
    if arg is None:
        return None
    path = Path(arg)
    if not path.exists() and isinstance(arg, str) and arg in bundled_scenarios():
        return bundled_scenarios()[arg]
    return path


def load_scenario(
    path: str | Path | None = None, overrides: Mapping[str, str] | None = None
) -> Scenario:
    """Load, override and validate a scenario TOML file (None: the paper's scenario).

    ``overrides`` maps dotted keys (``"synthesis.solver"``, ``"leaders[1].velocity"``) to TOML
    literals (``"[1.0, 0.0]"``); text that is not a TOML literal is taken as a bare string.
    The result passes every check, including ``uavform.controller.graph``'s reachability check.
    """
    return ScenarioVariants.read(path).load(overrides)


def scenario_from_text(text: str, source: Path, overrides: Mapping[str, str] | None = None,
                       label: str | None = None) -> Scenario:
    """The scenario of the TOML ``text`` of the file ``source`` (read, or about to be written:
    ``uavform init`` validates a file before it writes it), overridden and validated as
    :func:`load_scenario` does; ScenarioError (one line, naming ``label``, default ``source``)
    if it is not valid."""
    return ScenarioVariants(text, source, label).load(overrides)


class ScenarioVariants:
    """The scenarios of one scenario file's ``text`` with one set of overrides or another (a
    sweep's points): the text parsed once, each variant's overrides applied to its own copy of
    the tables they change, and validated as :func:`load_scenario` validates it, with the
    results of the validation's rules on tables no override changed reused
    (:class:`~uavform.orchestrator.scenario.validation.ValidationMemo`). ``source`` is the file
    (the scenario's default name and ``Scenario.source``), ``label`` names it in errors
    (default ``source``); ScenarioError (one line) when the text is not TOML."""

    def __init__(self, text: str, source: Path, label: str | None = None) -> None:
        self.text = text
        self.source = source
        self.label = str(source) if label is None else label
        try:
            self._document = tomllib.loads(text)
        except ValueError as exc:  # TOMLDecodeError, or an integer of more than 4300 digits
            raise ScenarioError(f"{self.label}: invalid TOML: {first_line(exc)}") from exc
        self._memo = ValidationMemo(self._document)

    @classmethod
    def read(cls, path: str | Path | None = None) -> ScenarioVariants:
        """The variants of the scenario file ``path`` (None: the paper's), read once
        (:func:`read_scenario_text`)."""
        if path is None:
            if not PAPER_SCENARIO.is_file():
                raise ScenarioError(
                    f"{PAPER_SCENARIO}: the paper's scenario file is missing; it ships as package "
                    "data in uavform/scenarios/ (reinstall uavform)"
                )
            path = PAPER_SCENARIO
        source = Path(path)
        return cls(read_scenario_text(source, str(path)), source, label=str(path))

    def load(self, overrides: Mapping[str, str] | None = None) -> Scenario:
        """The scenario with ``overrides`` (dotted key -> TOML literal, as :func:`load_scenario`
        takes them); ScenarioError (one line, naming the label and the key) if it is not valid."""
        raw = dict(self._document)  # the parsed text is never changed: each override copies its path
        overridden: list[str] = []
        for key, value_text in (overrides or {}).items():
            apply_override(raw, key, value_text, self.label, copy_path=True)
            overridden.append(key)
        if overridden:
            logger.info("scenario %s: overrides %s", self.label, ", ".join(overridden))
        scenario = validate(raw, self.label, overridden, default_name=self.source.stem, source=self.source,
                            memo=self._memo)
        logger.debug("loaded scenario %r from %s", scenario.name, self.label)
        return scenario


def read_scenario_text(source: Path, label: str) -> str:
    """The text of the scenario file ``source``: a regular file of at most
    :data:`MAX_FILE_BYTES` bytes, UTF-8. It is opened non-blocking, so that a FIFO does not
    hang the open, and checked with fstat on the open descriptor (no race with a rename)."""

    def fail(problem: str) -> ScenarioError:
        return ScenarioError(f"{label}: {problem}")

    try:
        fd = os.open(source, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise fail(f"cannot read scenario file: {getattr(exc, 'strerror', None) or exc}") from exc
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise fail("cannot read scenario file: it is a directory, not a TOML file")
        if not stat.S_ISREG(mode):
            raise fail("cannot read scenario file: not a regular file (a FIFO, socket or "
                       "device); give a TOML file")
        chunks, size = [], 0
        while size <= MAX_FILE_BYTES:  # at most MAX_FILE_BYTES + 1 bytes are read
            chunk = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        data = b"".join(chunks)
    except OSError as exc:
        raise fail(f"cannot read scenario file: {exc.strerror or exc}") from exc
    finally:
        os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise fail(f"scenario file is larger than {MAX_FILE_BYTES >> 20} MiB; a scenario is a few "
                   f"kB of TOML")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise fail(f"not a UTF-8 text file: {exc}") from exc
