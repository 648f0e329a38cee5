"""Every robustness key (issue 19) refused on the command line as any bad input is: exit code 2,
one line naming the key, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

BAD = [
    ("wind.steady=[1, 2]", "wind.steady"),
    ("wind.steady=[500, 0, 0]", "wind.steady[0]"),
    ('wind.gusts=[{start = 1, duration = -1, amplitude = [1, 0, 0]}]', "wind.gusts[0].duration"),
    ('wind.gusts=[{start = 1, duration = 1, amplitude = [1, 0, 0], uavs = [0]}]', "wind.gusts[0]"),
    ('wind.turbulence={intensity = "gale"}', "wind.turbulence.intensity"),
    ('wind.turbulence={intensity = "light", sigma = [1, 1, 1]}', "wind.turbulence.intensity"),
    ('wind.turbulence={intensity = "light", altitude = 1000}', "wind.turbulence.altitude"),
    ('wind.turbulence={sigma = [1, 1, 1], length_scale = [1, 1, 0]}', "wind.turbulence.length_scale[2]"),
    ('wind.turbulence={intensity = "light", airspeed = -2}', "wind.turbulence.airspeed"),
    ('disturbances=[{kind = "push", amplitude = [1, 0, 0]}]', "disturbances[0].kind"),
    ('disturbances=[{kind = "force", amplitude = [1, 0, 0], shape = "sine"}]', "disturbances[0]"),
    ('disturbances=[{kind = "force", amplitude = [1, 0, 0], phase = [1, 0, 0]}]', "disturbances[0].phase"),
    ('disturbances=[{kind = "force", amplitude = [1, 0, 0], start = 3, stop = 2}]', "disturbances[0].stop"),
    ("plant.assumed.mass=-1", "plant.assumed.mass"),
    ("plant.assumed.f_max=3", "plant.assumed.f_max"),
    ("plant.uav.9.mass=3", "plant.uav.9"),
    ("plant.uav.2.drag=-0.1", "plant.uav.2.drag"),
    ("plant.uav.2.assumed.k_tau=-1", "plant.uav.2.assumed.k_tau"),
]


@pytest.mark.parametrize("override, key", BAD)
def test_a_bad_robustness_key_exits_2_with_one_line_and_writes_nothing(cli, tmp_path: Path, override: str,
                                                                        key: str) -> None:
    code, out, err = cli("run", "--set", override, "--out", str(tmp_path / "out"), "--quiet")
    assert code == 2, (out, err)
    assert err.startswith("uavform: error: ") and err.count("\n") == 1 and key in err, err
    assert not (tmp_path / "out").exists() and not out
