"""`aerodash.Sim`: one vehicle stepped with CTBR or motor commands."""

import numpy as np
import pytest

import aerodash


def test_hover_thrust_hovers_and_more_thrust_climbs():
    sim = aerodash.Sim()
    g = 9.8066
    sim.step_ctbr(g, [0.0, 0.0, 0.0], steps=1000)
    assert sim.time_s == pytest.approx(1.0)
    assert np.abs(sim.pos_world).max() < 1e-6
    sim.step_ctbr(g + 2.0, [0.0, 0.0, 0.0], steps=1000)
    # About ½·2·1² = 1 m up after a second at +2 m/s² (motor lag costs a little).
    assert 0.7 < sim.pos_world[2] < 1.05 and sim.vel_world[2] > 1.5


def test_yaw_rate_turns_and_reset_puts_the_vehicle_back():
    sim = aerodash.Sim()
    sim.step_ctbr(9.8066, [0.0, 0.0, 1.0], steps=1000)
    assert sim.heading_rad > 0.5 and sim.omega_body[2] > 0.8
    sim.reset(pos_world=[1.0, 2.0, 3.0], yaw_rad=0.5, vel_world=[1.0, 0.0, 0.0])
    assert sim.time_s == 0.0 and sim.pos_world == [1.0, 2.0, 3.0] and sim.vel_world == [1.0, 0.0, 0.0]
    assert sim.heading_rad == pytest.approx(0.5)


def test_motor_commands_at_hover_speed_hover_and_the_vehicle_is_configurable():
    sim = aerodash.Sim(overrides={"sim.vehicle": "a300-km-as-kappa"})
    w = sim.hover_motor_speed_rad_s
    sim.step_motors([w] * 4, steps=500)
    assert np.abs(sim.pos_world).max() < 1e-6
    sim.step_motors([w * 1.1] * 4, steps=500)
    assert sim.pos_world[2] > 0.1
    assert sim.mass_kg == aerodash.Sim().mass_kg  # the same airframe, another yaw torque


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda s: s.step_ctbr(float("nan"), [0, 0, 0]), "thrust_mps2"),
        (lambda s: s.step_ctbr(9.8, [0, float("inf"), 0]), r"rates_body_rad_s\[1\]"),
        (lambda s: s.step_motors([1.0, 2.0, float("nan"), 3.0]), r"motor_speed_cmd_rad_s\[2\]"),
        (lambda s: s.reset(pos_world=[0, 0, float("nan")]), r"pos_world\[2\]"),
    ],
)
def test_bad_commands_raise_naming_the_field(call, field):
    with pytest.raises(aerodash.AerodashError, match=field):
        call(aerodash.Sim())


def test_unknown_vehicle_raises_naming_the_field():
    with pytest.raises(aerodash.AerodashError, match="vehicle"):
        aerodash.Sim(overrides={"sim.vehicle": "zeppelin"})
