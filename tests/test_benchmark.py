"""`companion bench` (companion/benchmark.py): the loopback loop step over real UDP and MAVLink,
the headroom verdict and the `companion fly` start-up warning. Figures are printed, never
asserted against a time (bench/ is where speed is judged)."""
import json
import math

from companion import benchmark, cli, flight
from companion.benchmark import BenchResult, StepTimes
from companion.config import load_config


def test_bench_command_times_both_steps_over_a_real_loopback(tmp_path, capsys):
    out = tmp_path / "bench.json"
    code = cli.main(["bench", "--seconds", "0.2", "--rate-hz", "250", "--controller", "frbfnn-adrc",
                     "--json", str(out)])
    text = capsys.readouterr().out
    r = json.loads(out.read_text())
    assert code == (0 if r["headroom"] >= 2.0 else 1)
    assert r["controller"] == "frbfnn-adrc" and r["rate_hz"] == 250.0 and r["period_us"] == 4000.0
    assert r["control"]["steps"] == 20000
    assert r["loop"]["steps"] == 100            # max(100, 0.2 s x 250 Hz): every tick got its sample
    for fig in (r["control"], r["loop"]):
        assert 0 < fig["median_us"] <= fig["p99_us"] <= fig["max_us"] < math.inf
    assert r["headroom"] == r["period_us"] / r["loop"]["p99_us"]
    assert "loop step (receive+parse+control+send+log)" in text and "headroom" in text


def test_loop_step_runs_the_configured_controller_on_parsed_samples():
    """The loopback's datagrams reach the loop as samples: one step per tick, the mission running."""
    cfg = load_config(None, {"controller.name": "adrc", "loop.rate_hz": 500.0})
    times = benchmark.loop_step_times(cfg, 60)
    assert len(times) == 60 and all(t > 0 for t in times)


def _result(loop_p99_us, rate=1000.0):
    return BenchResult("frbfnn-adrc", rate, StepTimes(10, 10.0, 12.0, 20.0),
                       StepTimes(10, 50.0, loop_p99_us, loop_p99_us), "test")


def test_headroom_is_period_over_p99_and_the_verdict_says_under_2x():
    assert _result(400.0).headroom == 2.5 and "-> OK" in _result(400.0).report()
    assert _result(500.0).headroom == 2.0 and "-> OK" in _result(500.0).report()
    low = _result(501.0)
    assert low.headroom < 2.0 and "LOW: under 2x" in low.report()


def test_fly_warns_at_start_only_when_the_headroom_is_under_2x(monkeypatch, capsys):
    cfg = load_config(None)
    monkeypatch.setattr(benchmark, "run_bench", lambda cfg, loop_s, control_steps: _result(800.0))
    flight._warn_headroom(cfg, 0.1)
    err = capsys.readouterr().err
    assert err.startswith("companion: warning: loop headroom 1.2x at 1000 Hz") and "800 us" in err
    monkeypatch.setattr(benchmark, "run_bench", lambda cfg, loop_s, control_steps: _result(450.0))
    flight._warn_headroom(cfg, 0.1)
    assert capsys.readouterr().err == ""


def test_a_failing_headroom_check_warns_and_lets_fly_go_on(monkeypatch, capsys):
    def broken(cfg, loop_s, control_steps):
        raise ValueError("network.model_file: no such file")
    monkeypatch.setattr(benchmark, "run_bench", broken)
    flight._warn_headroom(load_config(None), 0.1)
    assert capsys.readouterr().err.strip() == ("companion: warning: headroom check not run "
                                               "(ValueError: network.model_file: no such file)")

