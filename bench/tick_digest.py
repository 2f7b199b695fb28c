"""Fly the flights that tests/test_e2e_tick_digest.py pins and print their /tick digests, in the
form of its PINNED table (paste it there when a change is meant to change a flight).

    python bench/tick_digest.py            # the pinned flights (about 2 min, two at a time)
    python bench/tick_digest.py --full     # the same controllers over the whole paper missions too

Each flight is `companion sitl` in lockstep at 1 kHz: its own plant process, real UDP, a real log."""
from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_e2e_tick_digest import CHECK_EVERY, PINNED, fly  # noqa: E402

from companion.flightlog.digest import tick_checkpoints  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="also the whole paper missions (duration 0)")
    ap.add_argument("--jobs", type=int, default=2, help="flights at a time (default 2)")
    a = ap.parse_args(argv)
    flights = list(PINNED)
    if a.full:
        flights += [(s, c, o, m, 0.0) for s, c, o, m, _ in PINNED if m == "paper"]
    with tempfile.TemporaryDirectory() as tmp:
        with ThreadPoolExecutor(max_workers=a.jobs) as pool:
            results = list(pool.map(lambda i: fly(flights[i], Path(tmp) / f"f{i}", repin=True), range(len(flights))))
            checks = [[c for _, c in tick_checkpoints(log, CHECK_EVERY)] if log is not None else []
                      for _, _, _, log in results]
    print("PINNED = {")
    for flight, (p, n, digest, _) in zip(flights, results):
        status = "" if p.returncode == 0 else f"  # exit {p.returncode}: {p.stderr.strip().splitlines()[-1:]}"
        print(f"    {flight!r}: ({n}, {digest!r}),{status}")
    print("}")
    print("CHECKPOINTS = {")
    for flight, c in zip(flights, checks):
        print(f"    {flight!r}: {tuple(c)!r},")
    print("}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
