"""companion/health.py: the health state machine, by hand (times in s, counts cumulative)."""
import pytest

from companion.health import (MAV_STATE_ACTIVE, MAV_STATE_CRITICAL, MAV_STATE_STANDBY, SEV_CRITICAL,
                              SEV_ERROR, SEV_INFO, SEV_NOTICE, SEV_WARNING, HealthInputs, HealthMonitor)


def texts(reports):
    return [(r.severity, r.text) for r in reports]


def test_started_then_standby_until_the_controller_is_active_then_active():
    m = HealthMonitor()
    assert texts(m.start("frbfnn-adrc, torque")) == [(SEV_INFO, "companion: started (frbfnn-adrc, torque)")]
    assert m.system_status == MAV_STATE_STANDBY
    assert m.update(0.0, HealthInputs()) == []
    assert texts(m.update(0.1, HealthInputs(active=True))) == [(SEV_INFO, "companion: controller active")]
    assert m.system_status == MAV_STATE_ACTIVE
    assert m.update(0.2, HealthInputs(active=True)) == []          # no report per tick
    assert texts(m.update(0.3, HealthInputs())) == [(SEV_INFO, "companion: controller inactive")]
    assert m.system_status == MAV_STATE_STANDBY


def test_link_stale_sets_at_once_clears_only_after_clear_s_of_fresh_samples():
    m = HealthMonitor(clear_s=1.0)
    m.update(0.0, HealthInputs(active=True))
    assert texts(m.update(0.1, HealthInputs(active=True, link_stale=True))) == [
        (SEV_CRITICAL, "companion: link stale: holding level")]
    assert m.system_status == MAV_STATE_CRITICAL
    assert m.update(0.2, HealthInputs(active=True)) == []           # fresh, but not for 1 s yet
    assert m.update(0.3, HealthInputs(active=True, link_stale=True)) == []   # stale again: no repeat
    assert m.update(0.4, HealthInputs(active=True)) == []
    assert m.update(1.39, HealthInputs(active=True)) == []
    assert texts(m.update(1.41, HealthInputs(active=True))) == [(SEV_NOTICE, "companion: link fresh again")]
    assert m.system_status == MAV_STATE_ACTIVE


def test_network_fallback_and_logging_stopped_are_reported_once_and_never_clear():
    m = HealthMonitor(clear_s=0.0)
    r = m.update(0.0, HealthInputs(network_fallback=("roll", "yaw"), logging_stopped=True))
    assert texts(r) == [(SEV_WARNING, "companion: network off (roll,yaw): plain ESO"),
                        (SEV_ERROR, "companion: flight log stopped")]
    assert m.system_status == MAV_STATE_CRITICAL                  # degraded even before active
    assert m.update(5.0, HealthInputs()) == []                    # no "cleared" for these
    assert m.system_status == MAV_STATE_CRITICAL


def test_deadline_misses_over_the_fraction_in_a_window_report_and_clear():
    m = HealthMonitor(miss_fraction_max=0.05, window_s=1.0, clear_s=0.0)
    assert m.update(0.0, HealthInputs(steps=0, missed=0)) == []
    assert m.update(0.5, HealthInputs(steps=500, missed=400)) == []    # window not complete
    # window 0..1 s: 1000 steps, 50 missed = 5 %: not more than the limit
    assert m.update(1.0, HealthInputs(steps=1000, missed=50)) == []
    # window 1..2 s: 1000 steps, 60 missed = 6 %
    assert texts(m.update(2.0, HealthInputs(steps=2000, missed=110))) == [
        (SEV_WARNING, "companion: deadline misses 6% > 5%")]
    assert m.system_status == MAV_STATE_CRITICAL
    assert m.update(2.5, HealthInputs(steps=2500, missed=110)) == []   # held until the window ends
    assert texts(m.update(3.0, HealthInputs(steps=3000, missed=110))) == [
        (SEV_NOTICE, "companion: deadline misses back under 5%")]


def test_counters_that_restart_open_a_new_window_instead_of_a_negative_fraction():
    m = HealthMonitor(miss_fraction_max=0.0, window_s=1.0)
    m.update(0.0, HealthInputs(steps=1000, missed=10))
    assert m.update(1.0, HealthInputs(steps=5, missed=0)) == []   # a new flight's loop
    assert texts(m.update(2.0, HealthInputs(steps=1005, missed=1))) == [
        (SEV_WARNING, "companion: deadline misses 0% > 0%")]


def test_every_text_fits_statustext():
    m = HealthMonitor(miss_fraction_max=0.999)
    m.start("x" * 80)
    r = m.start("x" * 80) + m.update(0.0, HealthInputs(network_fallback=("roll", "pitch", "yaw")))
    assert r and all(len(x.text) <= 50 for x in r)


@pytest.mark.parametrize("kw", [{"miss_fraction_max": 1.0}, {"miss_fraction_max": -0.1},
                                {"window_s": 0.0}, {"clear_s": -1.0}])
def test_bad_parameters_are_refused(kw):
    with pytest.raises(ValueError):
        HealthMonitor(**kw)
