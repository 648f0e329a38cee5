"""The external disturbances Omega of a flight (``[[disturbances]]``), its gusts
(``[[wind.gusts]]``) and turbulence (``[wind.turbulence]``, :mod:`uavform.orchestrator.cosim.turbulence`),
sampled at every communication step and held over it, like the commands.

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
    from uavform.orchestrator.cosim.turbulence import DrydenTurbulence
    from uavform.orchestrator.scenario import DisturbanceSpec
    from uavform.orchestrator.scenario.model import GustSpec, TurbulenceSpec

__all__ = ["DisturbanceField"]


class DisturbanceField:
    """Omega and the gusty wind of every UAV at a time: :attr:`command` (UAVs x n, m/s^2, ENU
    formation axes), :attr:`force` (UAVs x 3, m/s^2, ENU), their sum :attr:`omega` (UAVs x 3),
    :attr:`wind` (UAVs x 3, m/s, ENU: the steady wind plus the gusts and the turbulence) and
    :attr:`acting` (UAVs: 1.0 where a disturbance's or a gust's window holds ``t``, or the
    turbulence blows, else 0.0), refilled by :meth:`at` (called once per step, in time order:
    the turbulence advances one step per call from its start); rows in the order of ``uav_ids``.
    ``seed`` and ``step`` (s) are the run's: the turbulence's stream and sampling step."""

    def __init__(self, specs: Sequence[DisturbanceSpec], uav_ids: Sequence[int], n: int,
                 gusts: Sequence[GustSpec] = (), steady: Sequence[float] = (0.0, 0.0, 0.0), *,
                 turbulence: TurbulenceSpec | None = None, seed: int = 0, step: float = 0.01) -> None:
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
        self._turbulence = turbulence
        self._field = None if turbulence is None else _dryden(turbulence, len(uav_ids), seed, step)
        #: The wind varies (gusts or turbulence): the wind inputs are set at every step.
        self.varying_wind = bool(gusts) or turbulence is not None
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
        if self.varying_wind:
            self.wind[:] = self._steady
            for gust, rows, amplitude in self._gusts:
                if gust.start <= t < gust.start + gust.duration:
                    self.acting[rows] = 1.0
                value = gust.profile(t)
                if value:
                    self.wind[rows] += value * amplitude
            if self._field is not None and t >= self._turbulence.start:  # the field from its start, step by step
                self.wind += self._field.next()  # (1, 3) for one field over the formation, else (UAVs, 3)
                self.acting[:] = 1.0


def _dryden(spec: TurbulenceSpec, n_uavs: int, seed: int, step: float) -> DrydenTurbulence:
    """The Dryden field(s) of ``spec``, sampled every ``step`` s, from the seed's own stream
    (:data:`uavform.orchestrator.scenario.model.TURBULENCE_STREAM`): one for the formation if
    correlated, else one per UAV in UAV order."""
    from uavform.orchestrator.cosim.turbulence import DrydenParameters, DrydenTurbulence
    from uavform.orchestrator.scenario.model import TURBULENCE_STREAM

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(TURBULENCE_STREAM,)))
    return DrydenTurbulence(DrydenParameters(spec.sigma, spec.length_scale), spec.airspeed, step,
                            1 if spec.correlated else n_uavs, rng, spec.direction)
