"""The heater rules' held-out drives run the coolant fit's own blower curve (issue 17 item 5:
a fit's model is rebuilt with everything it was made with)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from thermid.ident.days import frame_days
from thermid.ident.heater_rules import HeaterRulesFitter, predict_heater_energy
from thermid.sim.blower import BlowerCurve, default_blower_curve
from thermid.testbench.synthetic_days import synthetic_cd_drive


def _scaled(curve: BlowerCurve, factor: float) -> BlowerCurve:
    return BlowerCurve(curve.fan_settings, {k: tuple(factor * np.asarray(v)) for k, v in curve.flows_m3_s.items()},
                       source=f"x{factor}")


@pytest.fixture(scope="module")
def drives():
    return {f"V01/cd{i}": synthetic_cd_drive(seed=i, ambient_degC=a, n_cycles=1)
            for i, a in enumerate([-8, -4, -6])}


def test_held_out_drive_runs_the_coolant_fits_blower_curve(drives):
    ids = list(drives)
    days = frame_days(drives)
    strong = _scaled(default_blower_curve(), 1.4)
    plain = HeaterRulesFitter().fit(days[:2])
    with_curve = HeaterRulesFitter(coolant_blower=strong).fit(days[:2])
    held = days[2]
    p_plain = plain.predict(held)[:, 0]
    p_curve = with_curve.predict(held)[:, 0]
    # the library function with the same curve gives the fitter's prediction to the bit
    direct = predict_heater_energy(drives[ids[2]], with_curve.result_.extras["rules"], blower=strong)
    np.testing.assert_array_equal(p_curve, direct["predicted_W"])
    # the default curve passed explicitly is the default
    np.testing.assert_array_equal(
        p_plain, HeaterRulesFitter(coolant_blower=default_blower_curve()).fit(days[:2]).predict(held)[:, 0])
    # 40 % more air through the heater core draws more heat from the loop: the predicted
    # heater energy moves (the heater regulates the loop, so its power follows the draw)
    e_plain, e_curve = float(p_plain.sum()), float(p_curve.sum())
    assert abs(e_curve - e_plain) > 0.005 * e_plain, (e_plain, e_curve)
    # the result records the curve by value so the held-out energies can be rebuilt
    rec = with_curve.result_dict()["coolant_parameters"]["blower_curve"]
    assert BlowerCurve.from_dict(json.loads(json.dumps(rec))) == strong
    assert plain.result_dict()["coolant_parameters"]["blower_curve"] is None
