from sitl_plant.autopilot import modes


def test_custom_mode_offboard_and_auto_land():
    assert modes.OFFBOARD.custom_mode == 6 << 16 == 393216
    assert modes.AUTO_LAND.custom_mode == (4 << 16) | (6 << 24) == 100925440
    assert modes.unpack_custom_mode(100925440) == modes.AUTO_LAND


def test_base_mode_flags():
    assert modes.base_mode_flags(modes.OFFBOARD, armed=True) == 1 | 128
    assert modes.base_mode_flags(modes.OFFBOARD, armed=False, offboard_attitude=True) == 1 | 16
    assert modes.base_mode_flags(modes.AUTO_LAND, armed=False) == 1 | 4 | 8 | 16
    assert modes.base_mode_flags(modes.POSCTL, armed=True) == 1 | 64 | 16 | 128


def test_set_mode_parsing():
    assert modes.mode_from_set_mode(1, 6, 0) == modes.OFFBOARD
    assert modes.mode_from_set_mode(1, 4, 3) == modes.AUTO_LOITER
    assert modes.mode_from_set_mode(0, 6, 0) is None            # no CUSTOM flag
    assert modes.mode_from_set_mode(1, 9, 0) is None
    assert modes.mode_from_set_mode(1, float("nan"), 0) is None


def test_offboard_needs_signal_and_arming_rules():
    sm = modes.ModeStateMachine()
    assert sm.request_mode(modes.OFFBOARD, offboard_signal_ok=False)[0] == modes.RESULT_TEMPORARILY_REJECTED
    assert sm.mode == modes.BOOT_MODE
    assert sm.request_mode(modes.OFFBOARD, offboard_signal_ok=True)[0] == modes.RESULT_ACCEPTED
    assert sm.request_arm(True, False, landed=False, offboard_signal_ok=True)[0] != modes.RESULT_ACCEPTED
    assert sm.request_arm(True, False, landed=True, offboard_signal_ok=False)[0] != modes.RESULT_ACCEPTED
    assert sm.request_arm(True, False, landed=True, offboard_signal_ok=True)[0] == modes.RESULT_ACCEPTED
    assert sm.request_arm(False, False, landed=False, offboard_signal_ok=True)[0] != modes.RESULT_ACCEPTED
    assert sm.armed
    assert sm.request_arm(False, True, landed=False, offboard_signal_ok=True)[0] == modes.RESULT_ACCEPTED
    assert not sm.armed


def test_failsafe_forces_land_and_is_latched():
    sm = modes.ModeStateMachine(modes.OFFBOARD)
    sm.armed = True
    sm.enter_failsafe()
    assert sm.mode == modes.AUTO_LAND and sm.failsafe
    assert sm.request_mode(modes.POSCTL, True)[0] == modes.RESULT_TEMPORARILY_REJECTED
    sm.disarm()
    assert not sm.failsafe
