"""Errors that say which input of a domain object is wrong (:class:`KeyedError`).

A domain object (:class:`uavform.controller.graph.CommGraph`,
:class:`uavform.comms.emulation.LinkImpairment`, ...) checks its own inputs, once, and refuses a
bad one with a :class:`KeyedError`: ``key`` is a path into its arguments (``edges[1].sender``,
``loss``; ``""`` for the object as a whole) and the problem says what is wrong. A caller that
knows those inputs by other names, such as a scenario file (``graph.edges[1].sender``), writes
the error in its own keys with :meth:`KeyedError.under`, so that no rule is written twice.
"""

from __future__ import annotations

import re
from collections.abc import Callable

__all__ = ["KeyedError"]

_INPUT = re.compile(r"\{([A-Za-z_]\w*)\}")


class KeyedError(ValueError):
    """An input a domain object refuses; the one-line message is ``<owner>.<key>: <problem>``.

    The problem may name another input of the object as ``{name}``, ``name`` one of
    :attr:`INPUTS` (``"duplicate edge 2 <- 1 (also {edges}[0])"``); the message writes it as
    the plain name, :meth:`under` as the caller's key.
    """

    #: The inputs of the object that a problem may name as ``{name}``.
    INPUTS: tuple[str, ...] = ()

    def __init__(self, owner: str, key: str, problem: str) -> None:
        self.owner = owner
        self.key = key
        self._problem = problem
        super().__init__(f"{owner}.{key}: {self.problem()}" if key else f"{owner}: {self.problem()}")

    def problem(self, name: Callable[[str], str] = str) -> str:
        """What is wrong, every input it names written as ``name(input)``."""
        return _INPUT.sub(lambda m: name(m.group(1)) if m.group(1) in self.INPUTS else m.group(0),
                          self._problem)

    def under(self, name: Callable[[str], str]) -> tuple[str, str]:
        """``(key, problem)`` in a caller's keys: ``name(path)`` is the caller's key of the input
        path ``path`` (``"edges[1].sender"``, ``"n_uavs"``; ``""``: the whole object)."""
        return name(self.key), self.problem(name)
