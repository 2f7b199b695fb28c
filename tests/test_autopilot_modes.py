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


# ------------------------------------------------------------------ by hand, every branch (issue 12)
import pytest  # noqa: E402

M = modes


def test_mode_constants_are_px4s():
    assert (M.MAIN_MANUAL, M.MAIN_ALTCTL, M.MAIN_POSCTL, M.MAIN_AUTO, M.MAIN_ACRO, M.MAIN_OFFBOARD,
            M.MAIN_STABILIZED) == (1, 2, 3, 4, 5, 6, 7)
    assert (M.SUB_READY, M.SUB_TAKEOFF, M.SUB_LOITER, M.SUB_MISSION, M.SUB_RTL, M.SUB_LAND) == (1, 2, 3, 4, 5, 6)
    assert (M.FLAG_CUSTOM_MODE_ENABLED, M.FLAG_AUTO_ENABLED, M.FLAG_GUIDED_ENABLED, M.FLAG_STABILIZE_ENABLED,
            M.FLAG_MANUAL_INPUT_ENABLED, M.FLAG_SAFETY_ARMED) == (1, 4, 8, 16, 64, 128)
    assert (M.RESULT_ACCEPTED, M.RESULT_TEMPORARILY_REJECTED, M.RESULT_DENIED, M.RESULT_UNSUPPORTED,
            M.RESULT_FAILED) == (0, 1, 2, 3, 4)
    assert M.MAIN_NAMES == {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                            7: "STABILIZED"}
    assert M.AUTO_SUB_NAMES == {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
    assert (M.OFFBOARD, M.AUTO_LAND, M.AUTO_LOITER, M.POSCTL, M.BOOT_MODE) == (
        M.FlightMode(6, 0), M.FlightMode(4, 6), M.FlightMode(4, 3), M.FlightMode(3, 0), M.FlightMode(3, 0))


def test_pack_and_unpack_by_hand():
    assert M.pack_custom_mode(4, 3) == (4 << 16) | (3 << 24) == 0x03040000
    assert M.pack_custom_mode(7) == 0x00070000
    assert M.pack_custom_mode(0x1FF, 0x102) == 0x02FF0000          # one byte each
    assert M.pack_custom_mode(4.0, 6.0) == M.AUTO_LAND.custom_mode
    assert M.unpack_custom_mode(0x03040000) == M.FlightMode(4, 3)
    assert M.unpack_custom_mode(0xFF06FFFF) == M.FlightMode(6, 0xFF)  # reserved low bytes ignored
    assert M.FlightMode(5).custom_mode == 5 << 16


@pytest.mark.parametrize("mode, name, behaviour", [
    (M.FlightMode(1), "MANUAL", "level"), (M.FlightMode(2), "ALTCTL", "level"),
    (M.FlightMode(3), "POSCTL", "level"), (M.FlightMode(5), "ACRO", "level"),
    (M.FlightMode(6), "OFFBOARD", "offboard"), (M.FlightMode(7), "STABILIZED", "level"),
    (M.FlightMode(4, 1), "AUTO.READY", "loiter"), (M.FlightMode(4, 2), "AUTO.TAKEOFF", "loiter"),
    (M.FlightMode(4, 3), "AUTO.LOITER", "loiter"), (M.FlightMode(4, 4), "AUTO.MISSION", "loiter"),
    (M.FlightMode(4, 5), "AUTO.RTL", "loiter"), (M.FlightMode(4, 6), "AUTO.LAND", "land"),
    (M.FlightMode(4, 9), "AUTO.9", "loiter"), (M.FlightMode(9), "9", "level"),
])
def test_names_and_behaviours(mode, name, behaviour):
    assert (mode.name, mode.behaviour()) == (name, behaviour)


@pytest.mark.parametrize("mode, armed, att, flags", [
    (M.FlightMode(1), False, False, 1 | 64 | 16), (M.FlightMode(2), False, False, 1 | 64 | 16),
    (M.FlightMode(3), False, False, 1 | 64 | 16), (M.FlightMode(7), True, False, 1 | 128 | 64 | 16),
    (M.FlightMode(5), False, False, 1 | 64), (M.FlightMode(5), True, True, 1 | 128 | 64),
    (M.FlightMode(4, 3), True, False, 1 | 128 | 4 | 8 | 16),
    (M.FlightMode(6), False, False, 1), (M.FlightMode(6), True, True, 1 | 128 | 16),
    (M.FlightMode(9), True, True, 1 | 128),
])
def test_base_mode_flags_every_mode(mode, armed, att, flags):
    assert M.base_mode_flags(mode, armed, att) == flags
    if not att:
        assert M.base_mode_flags(mode, armed) == flags


@pytest.mark.parametrize("args, want", [
    ((1, 4, 6), M.AUTO_LAND), ((129, 6, 5), M.OFFBOARD),            # sub ignored outside AUTO
    ((1.0, 3.0, 0.0), M.POSCTL), ((3, 7, 0), M.FlightMode(7)), ((1, 1, 0), M.FlightMode(1)),
    ((1, 4, 0), None), ((1, 4, 7), None), ((1, 0, 0), None), ((1, 8, 0), None),
    ((2, 6, 0), None), ((float("inf"), 6, 0), None), ((1, 4, float("nan")), None),
    ((1, float("-inf"), 0), None),
])
def test_set_mode_every_branch(args, want):
    assert M.mode_from_set_mode(*args) == want


def test_request_mode_results_and_messages():
    sm = M.ModeStateMachine()
    assert sm.request_mode(M.OFFBOARD, False) == (1, "Switching to Offboard is currently not available")
    assert sm.request_mode(M.AUTO_LOITER, False) == (0, "")       # the signal only matters for OFFBOARD
    assert sm.mode == M.AUTO_LOITER
    sm.armed = True
    sm.enter_failsafe()
    assert sm.request_mode(M.POSCTL, True) == (1, "Failsafe active: landing") and sm.mode == M.AUTO_LAND
    assert sm.request_mode(M.AUTO_LAND, True) == (0, "") and sm.failsafe
    assert sm.request_mode(M.OFFBOARD, False)[0] == 1 and sm.failsafe      # no signal: still landing
    assert sm.request_mode(M.OFFBOARD, True) == (0, "") and not sm.failsafe and sm.mode == M.OFFBOARD


def test_failsafe_while_disarmed_does_not_block_a_mode():
    sm = M.ModeStateMachine()
    sm.enter_failsafe()
    assert sm.request_mode(M.POSCTL, True) == (0, "") and sm.mode == M.POSCTL and sm.failsafe


def test_arming_results_messages_and_flags():
    sm = M.ModeStateMachine()
    assert (sm.mode, sm.armed, sm.failsafe, sm.airborne_since_arming) == (M.POSCTL, False, False, False)
    assert sm.request_arm(False, False, True, True) == (0, "")           # disarm when disarmed
    assert sm.request_arm(True, False, False, True) == (1, "Arming denied: vehicle not landed")
    assert sm.request_arm(True, False, True, False) == (0, "Armed")       # POSCTL needs no signal
    assert sm.armed and not sm.airborne_since_arming
    assert sm.request_arm(True, False, False, False) == (0, "")           # already armed
    assert sm.request_arm(False, False, False, True) == (1, "Disarming denied: not landed") and sm.armed
    assert sm.request_arm(False, False, True, True) == (0, "Disarmed") and not sm.armed


def test_forced_arming_in_the_air_is_airborne():
    sm = M.ModeStateMachine(M.OFFBOARD)
    assert sm.request_arm(True, True, False, False) == (0, "Armed")
    assert sm.armed and sm.airborne_since_arming
    sm.enter_failsafe()
    assert sm.request_arm(False, True, False, True) == (0, "Disarmed")
    assert (sm.armed, sm.failsafe, sm.airborne_since_arming) == (False, False, False)


def test_arming_denied_reasons_in_order():
    sm = M.ModeStateMachine(M.OFFBOARD)
    assert sm.arming_denied(False, False) == "Arming denied: vehicle not landed"
    assert sm.arming_denied(True, False) == "Arming denied: no offboard signal"
    assert sm.arming_denied(True, True) == ""
    sm.failsafe = True
    assert sm.arming_denied(True, True) == "Arming denied: failsafe active"
    assert sm.request_arm(True, False, True, True) == (1, "Arming denied: failsafe active")
    assert not sm.armed
    assert M.ModeStateMachine(M.POSCTL).arming_denied(True, False) == ""
