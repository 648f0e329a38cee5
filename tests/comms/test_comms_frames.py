"""ENU <-> NED at the MAVLink boundary (comms.frames, and its use in comms.messages).

ENU: x east, y north, z up. NED: x north, y east, z down. x_ned = y_enu, y_ned = x_enu,
z_ned = -z_enu, identically for positions and velocities.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavform.comms.frames import enu_to_ned, enu_to_ned_xyz, ned_to_enu, ned_to_enu_xyz
from uavform.comms.messages import (
    frame_packet,
    leader_state_message,
    parse_datagram,
    payload_of,
    state_from_frame,
    uav_state_message,
)


def test_axes_by_hand() -> None:
    # 1 m east, 2 m north, 3 m up is 2 m north, 1 m east, -3 m down.
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    assert enu_to_ned_xyz(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert ned_to_enu_xyz(2.0, 1.0, -3.0) == (1.0, 2.0, 3.0)


def test_unit_vectors() -> None:
    east, north, up = np.eye(3)
    np.testing.assert_array_equal(enu_to_ned(east), [0.0, 1.0, 0.0])  # east is NED y
    np.testing.assert_array_equal(enu_to_ned(north), [1.0, 0.0, 0.0])  # north is NED x
    np.testing.assert_array_equal(enu_to_ned(up), [0.0, 0.0, -1.0])  # up is -down


def test_round_trip_is_exact_and_batched() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 4, 3)) * 1e3
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_array_equal(enu_to_ned(ned_to_enu(v)), v)
    for row in v.reshape(-1, 3)[:20]:
        assert enu_to_ned_xyz(*row) == tuple(enu_to_ned(row))
        assert ned_to_enu_xyz(*row) == tuple(ned_to_enu(row))


def test_rejects_wrong_shape() -> None:
    with pytest.raises(ValueError, match="3 components"):
        enu_to_ned([1.0, 2.0])
    with pytest.raises(ValueError, match="3 components"):
        ned_to_enu(np.zeros((3, 2)))


def test_messages_carry_ned_and_return_enu() -> None:
    """The boundary: LOCAL_POSITION_NED / POSITION_TARGET_LOCAL_NED fields are NED."""
    p_enu, v_enu = (1.5, -2.25, 10.0), (0.5, 0.25, -1.0)
    msg = uav_state_message(1.0, p_enu, v_enu)
    assert (msg.x, msg.y, msg.z) == (-2.25, 1.5, -10.0)
    assert (msg.vx, msg.vy, msg.vz) == (0.25, 0.5, 1.0)
    target = leader_state_message(1.0, p_enu, v_enu)
    assert (target.x, target.y, target.z, target.vx, target.vy, target.vz) == (-2.25, 1.5, -10.0, 0.25, 0.5, 1.0)
    for m in (msg, target):
        frame = parse_datagram(frame_packet(payload_of(m), 0, 1, 1, signed=False))
        sample = state_from_frame(frame)
        assert sample.position_enu == p_enu  # values exactly representable in float32
        assert sample.velocity_enu == v_enu


def test_planar_input_means_zero_altitude() -> None:
    msg = uav_state_message(0.0, np.array([3.0, 4.0]), [1.0, 2.0])
    assert (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz) == (4.0, 3.0, 0.0, 2.0, 1.0, 0.0)
