"""Excitation (control/excitation.py): doublets and chirps added to the attitude setpoint, by hand."""
import math

import pytest

from companion.config import ConfigError, load_config
from companion.control.excitation import (ExcitationParams, chirp, doublet, excitation_from_config,
                                          excitation_rad)


def params(**kw):
    d = dict(kind="doublet", amplitude_rad=(0.1, 0.05, 0.02), start_s=10.0, period_s=6.0,
             pulse_s=0.5, f0_hz=0.2, f1_hz=2.0, sweep_s=10.0)
    d.update(kw)
    return ExcitationParams(**d)


def test_unit_doublet_by_hand():
    assert [doublet(t, 0.5) for t in (-0.01, 0.0, 0.49, 0.5, 0.99, 1.0, 3.0)] == [0, 1, 1, -1, -1, 0, 0]


def test_unit_chirp_by_hand():
    # phi(tau) = f0 tau + (f1 - f0) tau^2 / (2 T): tau = 1, f0 = 0.25, f1 = 0.75, T = 2 -> 0.375
    assert chirp(1.0, 0.25, 0.75, 2.0) == pytest.approx(math.sin(2 * math.pi * 0.375), abs=1e-15)
    assert chirp(0.0, 0.25, 0.75, 2.0) == 0.0


def test_doublet_axes_take_turns_after_start():
    p = params()
    assert excitation_rad(9.99, p) == (0.0, 0.0, 0.0)            # before start_s
    assert excitation_rad(10.2, p) == (0.1, 0.0, 0.0)            # roll +, first pulse
    assert excitation_rad(10.7, p) == (-0.1, 0.0, 0.0)           # roll -, second pulse
    assert excitation_rad(12.2, p) == (0.0, 0.05, 0.0)           # pitch: a third of the period later
    assert excitation_rad(14.7, p) == (0.0, 0.0, -0.02)          # yaw: two thirds later, minus half
    assert excitation_rad(16.2, p) == (0.1, 0.0, 0.0)            # next period repeats


def test_chirp_lags_per_axis_and_repeats():
    p = params(kind="chirp", start_s=0.0, f0_hz=0.25, f1_hz=0.75, sweep_s=3.0)
    r, pi_, y = excitation_rad(1.0, p)
    assert r == pytest.approx(0.1 * math.sin(2 * math.pi * (0.25 + 0.5 / 6.0)))
    assert pi_ == 0.0 and y == 0.0                                 # pitch starts at 1 s, yaw at 2 s
    assert excitation_rad(2.0, p)[1] == pytest.approx(0.05 * math.sin(2 * math.pi * (0.25 + 0.5 / 6.0)))
    assert excitation_rad(4.0, p)[0] == pytest.approx(excitation_rad(1.0, p)[0])   # period sweep_s


def test_none_and_zero_amplitude_add_nothing():
    assert excitation_rad(20.0, params(kind="none")) == (0.0, 0.0, 0.0)
    assert excitation_rad(10.2, params(amplitude_rad=(0.0, 0.05, 0.0))) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("key, value", [("kind", "sine"), ("amplitude_rad", [0.5, 0, 0]),
                                        ("period_s", 0.0), ("pulse_s", 2.0), ("start_s", -1.0)])
def test_bad_excitation_config_names_the_key(key, value):
    with pytest.raises(ConfigError) as e:
        load_config(None, {f"excitation.{key}": value})
    assert e.value.key == f"excitation.{key}"


def test_default_config_excites_nothing():
    p = excitation_from_config(load_config(None).section("excitation"))
    assert p.kind == "none" and excitation_rad(30.0, p) == (0.0, 0.0, 0.0)
