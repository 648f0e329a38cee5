"""The names of the LMI backends of :func:`uavform.controller.synthesis.synthesize`.

Plain constants, no numpy: the scenario schema and the command line's parser (at ``--help``
time) read them from here.
"""

from __future__ import annotations

__all__ = ["DEFAULT_SOLVER", "SOLVERS"]

#: Accepted values of ``solver``: ``auto`` (casadi, falling back to clarabel), then the backends.
SOLVERS = ("auto", "casadi", "clarabel")
#: The backend choice where none is given (a call's, a scenario's).
DEFAULT_SOLVER = "auto"
