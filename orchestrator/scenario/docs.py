"""The generated part of docs/scenario.md: the [plant] key table (``python -m uavform.orchestrator.scenario``)."""

from __future__ import annotations

import logging
from pathlib import Path

from uavform.orchestrator.scenario.schema import SCHEMA, KeySpec

logger = logging.getLogger(__name__)

#: Markers around the generated ``[plant]`` rows in ``docs/scenario.md``.
PLANT_DOCS_BEGIN = ("<!-- [plant] keys: generated from uavform.plant.tiltrotor.PARAMETERS by "
                    "`python -m uavform.orchestrator.scenario`; do not edit -->")
PLANT_DOCS_END = "<!-- end of the generated [plant] keys -->"
SCENARIO_DOCS: Path = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"


def docs_row(spec: KeySpec) -> str:
    """The row of ``spec`` in the key tables of ``docs/scenario.md``."""
    cells = (f"`{spec.path}`", spec.kind.value, spec.unit or "-", spec.default_repr,
             spec.allowed or "-", spec.doc)
    return "| " + " | ".join(cells) + " |"


def plant_docs_table() -> str:
    """The ``[plant]`` key table of ``docs/scenario.md``, generated from :data:`SCHEMA`."""
    header = "| Key | Type | Unit, frame | Default | Allowed | Meaning |\n|---|---|---|---|---|---|"
    rows = [docs_row(spec) for spec in SCHEMA if spec.path == "plant" or spec.path.startswith("plant.")]
    return "\n".join([PLANT_DOCS_BEGIN, header, *rows, PLANT_DOCS_END])


def update_plant_docs(path: Path = SCENARIO_DOCS) -> bool:
    """Rewrite the generated ``[plant]`` table in ``path``; True if the file changed."""
    text = path.read_text(encoding="utf-8")
    start, end = text.index(PLANT_DOCS_BEGIN), text.index(PLANT_DOCS_END) + len(PLANT_DOCS_END)
    new = text[:start] + plant_docs_table() + text[end:]
    if new != text:
        path.write_text(new, encoding="utf-8")
        logger.info("updated the [plant] keys in %s", path)
    return new != text
