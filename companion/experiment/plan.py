"""The data-collection set: which flights `companion collect` flies. Pure: a seed in, specs out.

Section 5 of the paper trains on flights "under normal, payload and fault conditions". The default
set (`collection_plan(seed)`), 12 flights of the paper's path flown faster (`COLLECT_MISSION`):
  - 2 normal flights (no payload, no fault);
  - 3 payload flights, liquid 0..8 kg;
  - 6 fault flights, one per kind (gain, bias, loe) on a single motor and on a pair, at a random
    time inside the path phase, random magnitude and motors, random payload 0..8 kg;
  - 1 flight with 8 kg and a gain fault on a random pair (the paper's scenario 3 kind).
Every flight carries an excitation (alternately doublets and chirps, random amplitudes) so the data
span the network's input space, and the sensor noise of scenario3_noisy with its own plant seed.
The same seed gives the same specs, so the same scenario files and (lockstep) the same logs.
"""
from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field

# the paper's path (mission: section of companion/default.yaml) flown at 1 m/s with 1 s holds:
# ~52 s a flight instead of ~92 s, the set fits the 5-minute budget at 250 Hz
COLLECT_MISSION = {"hold_s": 1.0, "cruise_speed_mps": 1.0}
COLLECT_RATE_HZ = 250.0        # the paper's sets are 19,405 samples per 90 s (~4.6 ms a sample)
SENSOR_NOISE = {"attitude_rad": 0.0035, "gyro_rad_s": 0.0052, "accel_m_s2": 0.05, "pos_m": 0.02,
                "vel_m_s": 0.02}   # scenario3_noisy: Pixhawk-class EKF output, 1-sigma
TANK = {"lx_m": 0.25, "ly_m": 0.25, "offset_frd_m": [0, 0, 0.15], "damping_ratio": 0.05}
MAX_PAYLOAD_KG = 8.0
PAIRS = ((1, 2), (2, 3), (3, 4), (1, 4), (1, 3), (2, 4))
FAULT_RANGES = {"gain": (0.75, 0.95), "bias": (0.03, 0.10), "loe": (0.70, 0.95)}


@dataclass(frozen=True)
class FlightSpec:
    """One collection flight: what the plant's scenario file and the companion's config get."""
    name: str                       # scenario name, also in the log file name
    condition: str                  # normal | payload | fault
    payload_kg: float
    faults: tuple = ()              # ({t, motors, kind, magnitude}, ...) as the scenario file takes them
    excitation: dict = field(default_factory=dict)   # the config's excitation: section
    plant_seed: int = 0             # sitl-plant run --seed (sensor noise stream)

    def scenario(self, duration_s: float) -> dict:
        """The plant's scenario mapping (sitl_plant/scenario.py)."""
        d = {"name": self.name,
             "description": f"companion collect: {self.condition}, {self.payload_kg:.2f} kg, "
                            f"{len(self.faults)} fault(s), excitation {self.excitation.get('kind')}",
             "duration_s": float(duration_s),
             "initial": {"pos_ned": [0, 0, 0], "yaw_deg": 0},
             "sensors": {"seed": 0, "noise": dict(SENSOR_NOISE)}}
        if self.payload_kg > 0:
            d["payload"] = {"liquid_kg": float(self.payload_kg), "tank": dict(TANK)}
        if self.faults:
            d["faults"] = [dict(f) for f in self.faults]
        return d

    def to_dict(self) -> dict:
        d = asdict(self)
        d["faults"] = [dict(f) for f in self.faults]
        return d


def _excitation(rng: random.Random, i: int) -> dict:
    kind = "doublet" if i % 2 == 0 else "chirp"
    a = [round(rng.uniform(0.03, 0.08), 4), round(rng.uniform(0.03, 0.08), 4),
         round(rng.uniform(0.02, 0.06), 4)]
    return {"kind": kind, "amplitude_rad": a, "start_s": 0.0}


def _fault(rng: random.Random, kind: str, motors, t_range) -> dict:
    lo, hi = FAULT_RANGES[kind]
    m = round(rng.uniform(lo, hi), 3)
    if kind == "bias" and rng.random() < 0.5:
        m = -m
    return {"t": round(rng.uniform(*t_range), 2), "motors": list(motors), "kind": kind, "magnitude": m}


def collection_plan(seed: int, path_window_s: tuple) -> list[FlightSpec]:
    """The default set (module doc). path_window_s: (start, end) mission times (s) a fault may
    happen in (inside the path phase of COLLECT_MISSION)."""
    rng = random.Random(seed)
    specs: list[FlightSpec] = []

    def add(condition, payload, faults=()):
        i = len(specs)
        tag = "-".join(f"{f['kind']}{''.join(map(str, f['motors']))}" for f in faults) or condition
        specs.append(FlightSpec(name=f"collect{i:02d}-{tag}", condition=condition,
                                payload_kg=round(payload, 2), faults=tuple(faults),
                                excitation=_excitation(rng, i), plant_seed=rng.randrange(1, 2**31)))

    add("normal", 0.0)
    add("normal", 0.0)
    for k in range(3):       # spread over 0..8 kg, jittered
        add("payload", min(MAX_PAYLOAD_KG, max(0.0, (k + 1) * MAX_PAYLOAD_KG / 3 - rng.uniform(0, 2))))
    for kind in ("gain", "bias", "loe"):
        for n in (1, 2):
            motors = (rng.randint(1, 4),) if n == 1 else rng.choice(PAIRS)
            add("fault", rng.uniform(0.0, MAX_PAYLOAD_KG), [_fault(rng, kind, motors, path_window_s)])
    add("fault", MAX_PAYLOAD_KG, [_fault(rng, "gain", rng.choice(PAIRS), path_window_s)])
    return specs
