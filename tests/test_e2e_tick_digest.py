"""End to end: behaviour pinned. Lockstep flights at 1 kHz of the paper's three scenarios with the
default controller and with `adrc`, and one `rates` flight, each flown by `companion sitl` (a
separate companion process starting its own plant process, real UDP, a real MCAP log read back):
the /tick stream (less its wall-clock timing field) must hash to the digest recorded here.

A rework that must not change behaviour (the structure of the loop, the link, the configuration)
keeps every digest. A change that is meant to change a flight updates the digests in the same
commit and says why. Recompute them with `python bench/tick_digest.py` (it flies the same
flights; `--full` flies the whole missions too).

The plant flies `plant_model: paper` (every term beyond the paper's Eqs. 1-3 off, the <= 1.13
mixer), so that what is pinned is the companion's behaviour, not the plant's fidelity.

The digest covers every tick but the last TAIL_TICKS: at the very end of a flight the loop's stop
and the autopilot's disarm race, and under load a flight has been seen to log one tick fewer
(38101 for 38102); the count may differ by that much, the stream before it may not.

The flights are cut with --duration so that the suite stays short: scenario 1 (8 kg sloshing, no
fault) 12 s of mission; scenarios 2 and 3 36 s, past the gain faults at 35 s; all then land (the
cut hands the vehicle to AUTO.LAND mid-square, so these flights end "NO (position)": what is pinned
is the stream, not the verdict). The rates flight is the whole hover-step mission."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from concurrent.futures import ThreadPoolExecutor

import pytest
import yaml

from companion.flightlog import open_log
from companion.flightlog.digest import tick_digest

SCENARIOS = Path(__file__).resolve().parent.parent / "sitl_plant" / "scenarios"
TAIL_TICKS = 10         # ticks at the end left out of the digest (the end-of-flight race above)

# (scenario, controller, output, mission, duration_s) -> (ticks, digest of all but the last TAIL_TICKS)
PINNED = {
    ("scenario1", "frbfnn-adrc", "torque", "paper", 12.0): (15502, "8476e2baa9f22d1b"),
    ("scenario1", "adrc", "torque", "paper", 12.0): (15502, "2761210dc2c9f997"),
    ("scenario2", "frbfnn-adrc", "torque", "paper", 36.0): (38102, "d2f07e4b3cf603d1"),
    ("scenario2", "adrc", "torque", "paper", 36.0): (38102, "91cef8292d3e3f2f"),
    ("scenario3", "frbfnn-adrc", "torque", "paper", 36.0): (37902, "b61ab733600966bf"),
    ("scenario3", "adrc", "torque", "paper", 36.0): (37902, "f7ec931509dcbffd"),
    ("hover", "frbfnn-adrc", "rates", "hover-step", 0.0): (15880, "a7b334511384902b"),
}


def fly(flight, log_dir, repin=False, timeout_s=600):
    """Fly one pinned flight with `companion sitl`; (process, ticks, digest). The digest leaves out
    the last TAIL_TICKS of the pinned count or, with ``repin`` or a flight not pinned, of this one."""
    scenario, controller, output, mission, duration = flight
    log_dir.mkdir(parents=True)
    paper = log_dir / f"{scenario}.yaml"       # the shipped scenario on the paper's plant
    paper.write_text(yaml.safe_dump({**yaml.safe_load((SCENARIOS / f"{scenario}.yaml").read_text()),
                                     "plant_model": "paper"}))
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", "--scenario", str(paper),
                        "--controller", controller, "--output", output, "--mission", mission,
                        "--rate-hz", "1000", "--duration", str(duration), "--log-dir", str(log_dir)],
                       capture_output=True, text=True, timeout=timeout_s)
    logs = list(log_dir.glob("*.mcap"))
    if len(logs) != 1:
        return p, 0, ""
    log = open_log(logs[0])
    n_pinned = PINNED[flight][0] if flight in PINNED and not repin else tick_digest(log)[0]
    n, digest = tick_digest(log, limit=n_pinned - TAIL_TICKS)
    return p, n, digest


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp("digest")
    flights = list(PINNED)
    with ThreadPoolExecutor(max_workers=2) as pool:     # two flights at a time: one per core
        results = pool.map(lambda i: fly(flights[i], root / f"f{i}"), range(len(flights)))
        return dict(zip(flights, results))


@pytest.mark.parametrize("flight", list(PINNED), ids=lambda f: "-".join(str(x) for x in f))
def test_the_tick_stream_of_a_pinned_flight_is_unchanged(flown, flight):
    p, n, digest = flown[flight]
    assert "Traceback" not in p.stderr, p.stderr
    assert n > 0, p.stdout + p.stderr
    want_n, want_digest = PINNED[flight]
    assert want_n - TAIL_TICKS < n <= want_n + 1 and digest == want_digest, (
        f"{flight}: /tick stream changed: {n} ticks, digest {digest} (pinned {PINNED[flight]})")
