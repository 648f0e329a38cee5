"""``python -m orchestrator``: the uavform command line."""

from orchestrator.cli import main

raise SystemExit(main())
