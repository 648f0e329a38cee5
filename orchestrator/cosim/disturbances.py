"""The external disturbances Omega of a flight (``[[disturbances]]``) and its gusts
(``[[wind.gusts]]``), sampled at every communication step and held over it, like the commands.

``command`` disturbances are added to the law's commanded acceleration on its way to the FMU:
exactly the paper's model, where Omega enters as Bd = B. ``force`` disturbances are a force
mass * Omega on the airframe, through the FMU's ``dist_ax``, ``dist_ay``, ``dist_az`` inputs: the
inner loops see them only through their feedback. Several entries acting on one UAV add up.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from uavform.orchestrator.scenario import DisturbanceSpec
    from uavform.orchestrator.scenario.model import GustSpec

__all__ = ["DisturbanceField"]


class DisturbanceField:
    """Omega and the gusty wind of every UAV at a time: :attr:`command` (UAVs x n, m/s^2, ENU
    formation axes), :attr:`force` (UAVs x 3, m/s^2, ENU), their sum :attr:`omega` (UAVs x 3),
    :attr:`wind` (UAVs x 3, m/s, ENU: the steady wind plus the gusts) and :attr:`acting` (UAVs:
    1.0 where a disturbance's or a gust's window holds ``t``, else 0.0), refilled by :meth:`at`;
    rows in the order of ``uav_ids``."""

    def __init__(self, specs: Sequence[DisturbanceSpec], uav_ids: Sequence[int], n: int,
                 gusts: Sequence[GustSpec] = (), steady: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        row = {uav: k for k, uav in enumerate(uav_ids)}
        self._terms = [(spec, [row[u] for u in spec.uavs], np.asarray(spec.amplitude[:n] if spec.kind == "command"
                                                                      else spec.amplitude, dtype=float))
                       for spec in specs]
        self._gusts = [(gust, [row[u] for u in gust.uavs], np.asarray(gust.amplitude, dtype=float)) for gust in gusts]
        self.command = np.zeros((len(uav_ids), n))
        self.force = np.zeros((len(uav_ids), 3))
        self._steady = np.asarray(steady, dtype=float)
        self.wind = np.tile(self._steady, (len(uav_ids), 1))
        self.has_command = any(spec.kind == "command" for spec in specs)
        self.has_force = any(spec.kind == "force" for spec in specs)
        self.has_gusts = bool(gusts)
        self.omega = np.zeros((len(uav_ids), 3))
        self.acting = np.zeros(len(uav_ids))
        self._n = n

    def at(self, t: float) -> None:
        """Fill :attr:`command`, :attr:`force` and :attr:`wind` with their values at ``t`` (s)."""
        self.command[:] = 0.0
        self.force[:] = 0.0
        self.acting[:] = 0.0
        for spec, rows, amplitude in self._terms:
            if spec.start <= t < spec.stop:
                self.acting[rows] = 1.0
            target = self.command if spec.kind == "command" else self.force
            if spec.shape == "sine" and any(spec.phase):  # a phase per axis
                target[rows] += spec.vector(t)[:target.shape[1]]
                continue
            value = spec.profile(t)
            if value:
                target[rows] += value * amplitude
        self.omega[:] = self.force
        self.omega[:, :self._n] += self.command
        if self._gusts:
            self.wind[:] = self._steady
            for gust, rows, amplitude in self._gusts:
                if gust.start <= t < gust.start + gust.duration:
                    self.acting[rows] = 1.0
                value = gust.profile(t)
                if value:
                    self.wind[rows] += value * amplitude
