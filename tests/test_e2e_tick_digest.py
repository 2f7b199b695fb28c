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
cut hands the vehicle to AUTO.LAND mid-square: what is pinned is the stream, not the verdict). The rates flight is the whole hover-step mission."""
from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path
from concurrent.futures import ThreadPoolExecutor

import pytest
import yaml

from companion.flightlog import open_log
from companion.flightlog.digest import tick_checkpoints, tick_digest

SCENARIOS = Path(__file__).resolve().parent.parent / "sitl_plant" / "scenarios"
TAIL_TICKS = 10         # ticks at the end left out of the digest (the end-of-flight race above)
CHECK_EVERY = 4000      # a failure names the first stretch of this many ticks that changed

# (scenario, controller, output, mission, duration_s) -> (ticks, digest of all but the last TAIL_TICKS)
PINNED = {
    ('scenario1', 'frbfnn-adrc', 'torque', 'paper', 12.0): (19001, 'f35a460dd8394fa6'),
    ('scenario1', 'adrc', 'torque', 'paper', 12.0): (19001, '030917a666ec86dd'),
    ('scenario2', 'frbfnn-adrc', 'torque', 'paper', 36.0): (41001, '15b172d9c6c1b5e0'),
    ('scenario2', 'adrc', 'torque', 'paper', 36.0): (41001, 'c5f95960bdb30ff4'),
    ('scenario3', 'frbfnn-adrc', 'torque', 'paper', 36.0): (42514, 'cdc62a622f4277fc'),
    ('scenario3', 'adrc', 'torque', 'paper', 36.0): (42515, 'a96208cdb7525d74'),
    ('hover', 'frbfnn-adrc', 'rates', 'hover-step', 0.0): (19537, '396bc51b7671703d'),
}
# the same flights' running digest every CHECK_EVERY ticks (bench/tick_digest.py prints both)
CHECKPOINTS = {
    ('scenario1', 'frbfnn-adrc', 'torque', 'paper', 12.0): ('907b6681', '67793b93', '817da6cd', '6fe4ddd5'),
    ('scenario1', 'adrc', 'torque', 'paper', 12.0): ('907b6681', 'a6034699', '35e2ef19', '496f033f'),
    ('scenario2', 'frbfnn-adrc', 'torque', 'paper', 36.0): ('5319e89a', '63182f3f', 'a8c93b43', 'c21fb47c', 'a4178836', 'aaebcfe0', '4d18b74f', 'c489b2ec', 'e8aeeec0', 'c1353079'),
    ('scenario2', 'adrc', 'torque', 'paper', 36.0): ('18a89190', '012db09f', '24afc0ed', '728a0d21', '02db0137', 'ceb7bfb9', '8b7de3b2', '96b2d3a5', '1dab2289', '90253ff9'),
    ('scenario3', 'frbfnn-adrc', 'torque', 'paper', 36.0): ('2e7cda0c', '39fdefb2', 'bb0f2678', '924eb8b6', 'a1a2865e', 'fe4179cc', 'fc804c2a', '8622365a', '157ae517', 'a5c7c7ac'),
    ('scenario3', 'adrc', 'torque', 'paper', 36.0): ('2e7cda0c', 'efc4e36d', '80d06d43', '864af88e', '17338a65', '1c59c90a', '0eaa9bb0', '645393d2', '7ce822f9', '18c301e6'),
    ('hover', 'frbfnn-adrc', 'rates', 'hover-step', 0.0): ('6be07b6a', 'c1575660', 'd5b7aecd', 'be30f619'),
}


def fly(flight, log_dir, repin=False, timeout_s=600):
    """Fly one pinned flight with `companion sitl`; (process, ticks, digest, log or None). The digest
    leaves out the last TAIL_TICKS of the pinned count or, with ``repin`` or a flight not pinned,
    of this one."""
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
        return p, 0, "", None
    log = open_log(logs[0])
    n_pinned = PINNED[flight][0] if flight in PINNED and not repin else tick_digest(log)[0]
    n, digest = tick_digest(log, limit=n_pinned - TAIL_TICKS)
    return p, n, digest, log


def diagnosis(flight, p, log) -> str:
    """Where a changed flight first departs from its pin, what the log says around there, and how
    the processes ended: what a failure on a machine nobody can look at must carry."""
    lines = [line for line in p.stdout.splitlines() if line.startswith(("end:", "link:"))]
    for line in p.stderr.splitlines():           # the plant's own report, when it was kept
        if line.startswith("plant output: ") and Path(line.split()[2]).exists():
            lines += [x for x in Path(line.split()[2]).read_text(errors="replace").splitlines()
                      if "lockstep" in x or "counters" in x]
    if log is None:
        return "\n".join(lines + p.stderr.splitlines()[-5:])
    got = [c for _, c in tick_checkpoints(log, CHECK_EVERY)]
    want = CHECKPOINTS.get(flight, ())
    first = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), None)
    if first is None:
        lines.append(f"every {CHECK_EVERY}-tick checkpoint matches ({len(got)} flown, {len(want)} "
                     f"pinned): the change is in the last ticks")
        t0, t1 = min(len(got), len(want)) * CHECK_EVERY / 1000.0 - 1.0, float("inf")
    else:
        lines.append(f"first change in ticks {first * CHECK_EVERY}..{(first + 1) * CHECK_EVERY}")
        t0, t1 = first * CHECK_EVERY / 1000.0 - 1.0, (first + 1) * CHECK_EVERY / 1000.0
    for t, m in log.messages("/events"):
        if t0 <= t <= t1 or "lockstep" in m["message"] or "stale" in m["message"]:
            lines.append(f"  event {t:.3f} {m['message']}")
    return "\n".join(lines[:60])


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp("digest")
    flights = list(PINNED)
    with ThreadPoolExecutor(max_workers=2) as pool:     # two flights at a time: one per core
        results = pool.map(lambda i: fly(flights[i], root / f"f{i}"), range(len(flights)))
        return dict(zip(flights, results))


def _matches(flight, n, digest) -> bool:
    want_n, want_digest = PINNED[flight]
    return want_n - TAIL_TICKS < n <= want_n + 1 and digest == want_digest


@pytest.mark.parametrize("flight", list(PINNED), ids=lambda f: "-".join(str(x) for x in f))
def test_the_tick_stream_of_a_pinned_flight_is_unchanged(flown, flight, tmp_path):
    """A flight that departs from its pin is flown once more, alone: a change of behaviour departs
    again and fails. One that then matches passes with a warning carrying where the first one
    departed (a lockstep flight two at a time on a loaded 2-core machine departed once, cause not
    yet found: docs/testing.md)."""
    p, n, digest, log = flown[flight]
    assert "Traceback" not in p.stderr, p.stderr
    assert n > 0, p.stdout + p.stderr
    if _matches(flight, n, digest):
        return
    first = (f"{flight}: /tick stream changed: {n} ticks, digest {digest} (pinned {PINNED[flight]})\n"
             + diagnosis(flight, p, log))
    p2, n2, digest2, log2 = fly(flight, tmp_path / "again")
    assert _matches(flight, n2, digest2), (
        first + f"\nflown again alone: {n2} ticks, digest {digest2}\n" + diagnosis(flight, p2, log2))
    warnings.warn(f"pinned flight departed once, matched when flown again alone:\n{first}")
