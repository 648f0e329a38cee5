"""The test suite (``python3 -m pytest``; README.md, "Development").

tests/ and its folders are packages: a test module is imported by its dotted name
(``tests.orchestrator.runs.test_run``), so that two folders may hold modules of the same name and
shared constants are imported from here (``from tests import REPO``), never from a conftest.
Shared fixtures live in the conftest.py of the folder whose tests share them: tests/conftest.py
for the whole suite, tests/comms/conftest.py, tests/orchestrator/conftest.py, tests/plant/conftest.py.
The folders under tests/orchestrator/ mirror orchestrator/ (cosim/, runs/, sweeps/, analysis/);
the files directly in tests/orchestrator/ test a whole command or the scenario files.
"""

from __future__ import annotations

from pathlib import Path

#: The repository checkout the tests run from.
REPO = Path(__file__).resolve().parents[1]
