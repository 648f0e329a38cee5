"""The formation gains published in the paper (Section 4), for the planar case n = 2.

The paper prints one row per gain, the same for x and y: ``Kr = [-1.4428, -13.0127]``
(Eq. 25) and ``Kc = [-0.5660, -5.1050]`` (Eq. 26), acting on (position, velocity). Written
here as 2 x 4 matrices on the error state ``xi~ = [p~_x, p~_y, v~_x, v~_y]`` of Eq. 2 (m, m/s),
so ``u = Kr xi~`` is an acceleration command in m/s^2: the position entries are in 1/s^2,
the velocity entries in 1/s. ``uavform synthesize --gains paper`` analyses them; a scenario
flies them with ``synthesis.gains = "paper"``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER_KC", "PAPER_KR"]

#: Leader-tracking gain Kr of Eq. 25, 2 x 4 on [p~; v~] (1/s^2, 1/s).
PAPER_KR = np.kron([[-1.4428, -13.0127]], np.eye(2)) + 0.0  # + 0.0: no negative zeros

#: Consensus gain Kc of Eq. 26, 2 x 4 on [p~; v~] (1/s^2, 1/s).
PAPER_KC = np.kron([[-0.5660, -5.1050]], np.eye(2)) + 0.0
