"""sitl_plant/sim.py AirborneRecord: the plant's own record of a disarm off the ground and of zero
thrust obeyed in the air (what the end-to-end tests of issue 20 assert on), tick by tick by hand."""
from sitl_plant.sim import AirborneRecord


def heights(*hs):
    it = iter(hs)
    return lambda: next(it)


def test_a_disarm_on_the_ground_and_zero_thrust_on_the_ground_are_not_recorded():
    r = AirborneRecord()
    r.update(True, True, 0.0, heights())          # armed, on the ground, idle: fine
    r.update(False, True, 0.0, heights())         # disarmed on the ground: fine
    assert (r.highest_disarm_m, r.zero_thrust_ticks) == (None, 0)
    assert r.summary() == "highest disarm off the ground none, 0 ticks armed in the air at zero thrust"


def test_zero_thrust_in_the_air_counts_each_tick_and_a_disarm_in_the_air_keeps_the_highest():
    r = AirborneRecord()
    r.update(True, False, 0.5, heights())         # flying
    r.update(True, False, 0.0, heights())         # zero thrust obeyed in the air: 1
    r.update(True, False, 0.0, heights())         # 2
    r.update(False, False, 0.0, heights(8.2))     # disarmed 8.2 m up (the forced disarm)
    r.update(False, False, 0.0, heights())        # falling disarmed: no new disarm
    r.update(True, True, 0.0, heights())          # re-armed on the ground
    r.update(True, False, 0.3, heights())
    r.update(False, False, 0.0, heights(0.05))    # a lower disarm does not replace the highest
    assert r.highest_disarm_m == 8.2 and r.zero_thrust_ticks == 2
    assert r.summary() == "highest disarm off the ground 8.20 m, 2 ticks armed in the air at zero thrust"
