"""``python -m uavform``: the uavform command line."""

from uavform.orchestrator.cli import main

raise SystemExit(main())
