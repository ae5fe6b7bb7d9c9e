"""``setpoint.kind: path`` through the config and the runner (drawn setpoints)."""

import numpy as np
import pytest

from ballplate_cli import run_config
from ballplate_cli.config import ConfigError, config_from_dict
from ballplate_cli.setpoints.setpoint import rose_curve


def test_a_csv_sampled_from_the_quadrifolium_tracks_like_the_rose(tmp_path):
    x, y = rose_curve(2, 1, 0.15, 1.0)
    t = np.linspace(0.0, 1.0, 241)[:-1]
    f = tmp_path / "quad.csv"
    f.write_text("x,y,t\n" + "\n".join(f"{a:.12g},{b:.12g},{c:.12g}" for a, b, c in zip(x(t), y(t), 6.0 * t)))  # t within one 6 s period
    rose = run_config({"setpoint": {"kind": "rose", "period": 6.0}})
    path = run_config({"setpoint": {"kind": "path", "file": str(f), "period": 6.0}})
    assert path["status"] == rose["status"] == "stable"
    assert path["lsed_normalized"] == pytest.approx(rose["lsed_normalized"], rel=0.01)


def test_shipped_example_path_is_tracked():
    out = run_config(config_from_dict({"setpoint": {"kind": "path", "file": "configs/paths/rounded_square.csv",
                                                    "period": 8.0}}).resolved())
    assert out["status"] == "stable" and out["lsed_normalized"] < 1e-3


@pytest.mark.parametrize("sp, msg", [({"kind": "path"}, "needs setpoint.file"),
                                     ({"kind": "path", "file": "missing.csv"}, "not found")])
def test_path_errors_name_the_field(sp, msg):
    with pytest.raises(ConfigError) as info:
        config_from_dict({"setpoint": sp})
    assert info.value.field == "setpoint.file" and msg in str(info.value)
