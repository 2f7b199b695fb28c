"""End to end: behaviour pinned. Lockstep flights at 1 kHz of the paper's three scenarios with the
default controller and with `adrc`, and one `rates` flight, each flown by `companion sitl` (a
separate companion process starting its own plant process, real UDP, a real MCAP log read back):
the /tick stream (less its wall-clock timing field) must hash to the digest recorded here.

A rework that must not change behaviour (the structure of the loop, the link, the configuration)
keeps every digest. A change that is meant to change a flight updates the digests in the same
commit and says why. Recompute them with `python bench/tick_digest.py` (it flies the same
flights; `--full` flies the whole missions too).

The flights are cut with --duration so that the suite stays short: scenario 1 (8 kg sloshing, no
fault) 12 s of mission; scenarios 2 and 3 36 s, past the gain faults at 35 s; all then land (the
cut hands the vehicle to AUTO.LAND mid-square, so these flights end "NO (position)": what is pinned
is the stream, not the verdict). The rates flight is the whole hover-step mission."""
from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from companion.flightlog import open_log
from companion.flightlog.digest import tick_digest

# (scenario, controller, output, mission, duration_s) -> (ticks, digest)
PINNED = {
    ("scenario1", "frbfnn-adrc", "torque", "paper", 12.0): (15502, "63a74de1bc8d2c22"),
    ("scenario1", "adrc", "torque", "paper", 12.0): (15502, "aebafe80c3816d5b"),
    ("scenario2", "frbfnn-adrc", "torque", "paper", 36.0): (38102, "6ed34e58ae84e4c5"),
    ("scenario2", "adrc", "torque", "paper", 36.0): (38102, "3892d482733c7fc8"),
    ("scenario3", "frbfnn-adrc", "torque", "paper", 36.0): (37902, "aed010d9f382555d"),
    ("scenario3", "adrc", "torque", "paper", 36.0): (37902, "0cf306ad7221a176"),
    ("hover", "frbfnn-adrc", "rates", "hover-step", 0.0): (15880, "d30413c2e19a6430"),
}


def fly(flight, log_dir, timeout_s=600):
    """Fly one pinned flight with `companion sitl`; (process, ticks, digest)."""
    scenario, controller, output, mission, duration = flight
    p = subprocess.run([sys.executable, "-m", "companion", "sitl", "--scenario", scenario,
                        "--controller", controller, "--output", output, "--mission", mission,
                        "--rate-hz", "1000", "--duration", str(duration), "--log-dir", str(log_dir)],
                       capture_output=True, text=True, timeout=timeout_s)
    logs = list(log_dir.glob("*.mcap"))
    if len(logs) != 1:
        return p, 0, ""
    n, digest = tick_digest(open_log(logs[0]))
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
    assert (n, digest) == PINNED[flight], (
        f"{flight}: /tick stream changed: {n} ticks, digest {digest} (pinned {PINNED[flight]})")
