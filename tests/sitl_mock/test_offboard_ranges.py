"""The mock refuses absurd (finite) setpoints as it refuses non-finite ones."""

import types

from sitl_mock.offboard import OffboardInput, accept_attitude_target


def _rates(r, thrust=0.5, mask=128):
    return types.SimpleNamespace(type_mask=mask, thrust=thrust, body_roll_rate=r,
                                 body_pitch_rate=0.0, body_yaw_rate=0.0, q=(1.0, 0, 0, 0))


def test_absurd_body_rate_is_refused_and_a_sane_one_accepted():
    inp = OffboardInput()
    assert accept_attitude_target(inp, _rates(1e9), 1.0) == "body rate absurd"
    assert inp.kind == ""
    assert accept_attitude_target(inp, _rates(2.0), 1.0) is None
    assert inp.kind == "rates" and inp.omega_frd_rad_s[0] == 2.0
