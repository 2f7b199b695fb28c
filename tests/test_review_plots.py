"""`companion review LOG --out DIR` plots (analysis/review_plots.py): a complete log, a
truncated one, and one from a 'real' flight without the SITL-only channels."""
import math

from companion.cli import main
from companion.analysis.review_plots import flight_events, review_plots
from companion.flightlog import FlightLogWriter, open_log, run_metadata

PNGS = ("attitude.png", "observer.png", "commands.png")


def write(path, n=600, sitl=True, internals=True):
    w = FlightLogWriter(path, run_metadata("scenario3", "frbfnn-adrc", "x: 1\n"), {},
                        flush_interval_s=0.001)
    for k in range(n):
        t = 0.004 * k
        roll = 0.05 * math.sin(t * 3)
        w.vehicle_state(t, (1, 0, 0, 0), (0.1, 0, 0), (0, 0, -2), (0, 0, 0), (roll, 0.01, 0.0))
        w.setpoint(t, 0.0, 0.0, 0.0, 260.0, (0, 0, -2), (0, 0, 0), "path")
        if internals:
            w.control_axes(t, {a: {"z1": roll, "z2": 0.1, "z3": 0.5, "nn": 0.1, "u": 1.0, "u_sat": 1.0,
                                   "x_d": 0.0} for a in ("roll", "pitch", "yaw")})
        w.command(t, (1.0, 0.0, 0.0), 260.0, (0.01, 0, 0, 0.55), "torque")
        if sitl:
            w.motors(t, [0.5, 0.52, 0.5, 0.48])
    w.event(0.5, "INFO", "mode POSCTL -> OFFBOARD")
    if sitl:
        w.event(1.0, "WARNING", "autopilot: SIM: motor 2 fault gain 0.8 at 1.00 s")
    w.event(0.2, "INFO", "faults scheduled: none")     # no fault report (INFO)
    w.close()


def _check(out):
    for name in PNGS:
        assert (out / name).stat().st_size > 20_000, name


def test_plots_of_a_complete_log_mark_faults_and_modes(tmp_path):
    write(tmp_path / "a.mcap")
    faults, modes = flight_events(open_log(tmp_path / "a.mcap"))
    assert [t for t, _ in faults] == [1.0] and [t for t, _ in modes] == [0.5]
    paths = review_plots(tmp_path / "a.mcap", tmp_path / "plots")
    assert [p.name for p in paths] == list(PNGS)
    _check(tmp_path / "plots")


def test_plots_of_a_truncated_log(tmp_path):
    write(tmp_path / "a.mcap", n=3000)
    data = (tmp_path / "a.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])     # power lost mid-flight
    log = open_log(tmp_path / "cut.mcap")
    assert not log.complete and 0 < log.count("/vehicle/state") < 3000
    assert main(["review", str(tmp_path / "cut.mcap"), "--out", str(tmp_path / "plots")]) == 0
    _check(tmp_path / "plots")


def test_plots_of_a_real_flight_without_sitl_channels(tmp_path, capsys):
    # a real autopilot that streams no ACTUATOR_OUTPUT_STATUS and a px4-like log without internals
    write(tmp_path / "real.mcap", sitl=False, internals=False)
    log = open_log(tmp_path / "real.mcap")
    assert log.count("/motors") == 0 and log.count("/control/axes") == 0
    assert main(["review", str(tmp_path / "real.mcap"), "--out", str(tmp_path / "plots")]) == 0
    out = capsys.readouterr().out
    assert all(f"plot: {tmp_path / 'plots' / n}" in out for n in PNGS)
    _check(tmp_path / "plots")
