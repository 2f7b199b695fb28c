"""Flight-log rotation: the policy by hand on names/sizes/times, and applied to a tmp directory."""
import os

from companion.service.rotation import LogFile, RotationPolicy, plan_rotation, rotate_logs
from companion.settings import RotationSettings

DAY = 86400.0
MB = 1_000_000


def flight(day: int, size_mb: float, plant_txt: bool = False):
    stem = f"202607{day:02d}-120000_scenario3_frbfnn-adrc"
    files = [LogFile(stem + ".mcap", int(size_mb * MB), day * DAY)]
    if plant_txt:
        files.append(LogFile(stem + ".plant.txt", 1000, day * DAY))
    return files


def names(plan):
    return [n for n, _ in plan]


def test_size_bound_deletes_oldest_flights_first_with_their_plant_output():
    files = flight(1, 400, plant_txt=True) + flight(2, 400) + flight(3, 400) + flight(4, 400)
    plan = plan_rotation(files, 5 * DAY, RotationPolicy(max_total_bytes=1000 * MB, keep_newest=1))
    # 1600 MB: the oldest two go (-> 800 MB), their .plant.txt with them
    assert names(plan) == ["20260701-120000_scenario3_frbfnn-adrc.mcap",
                           "20260701-120000_scenario3_frbfnn-adrc.plant.txt",
                           "20260702-120000_scenario3_frbfnn-adrc.mcap"]
    assert all("over 1000 MB" in r for _, r in plan)


def test_age_bound_and_keep_newest_protects_recent_flights_even_when_old():
    files = flight(1, 1) + flight(2, 1) + flight(3, 1)
    pol = RotationPolicy(max_age_s=10 * DAY, keep_newest=2)
    assert names(plan_rotation(files, 40 * DAY, pol)) == ["20260701-120000_scenario3_frbfnn-adrc.mcap"]
    # all three are over 10 days old at day 40: the 3 newest are kept whatever their age
    assert plan_rotation(files, 40 * DAY, RotationPolicy(max_age_s=10 * DAY, keep_newest=3)) == []
    # at day 11.5 day 1 is 10.5 days old (goes), day 2 is 9.5 (stays)
    assert names(plan_rotation(files, 11.5 * DAY, RotationPolicy(max_age_s=10 * DAY, keep_newest=1))) == [
        "20260701-120000_scenario3_frbfnn-adrc.mcap"]


def test_free_space_bound_counts_what_each_deletion_frees():
    files = flight(1, 300) + flight(2, 300) + flight(3, 300)
    pol = RotationPolicy(min_free_bytes=1000 * MB, keep_newest=1)
    plan = plan_rotation(files, 4 * DAY, pol, free_bytes=500 * MB)
    assert names(plan) == ["20260701-120000_scenario3_frbfnn-adrc.mcap",
                           "20260702-120000_scenario3_frbfnn-adrc.mcap"]      # 500 -> 800 -> 1100 MB
    assert plan_rotation(files, 4 * DAY, pol, free_bytes=None) == []         # unknown: not applied


def test_bounds_off_and_foreign_files_never_touched():
    files = flight(1, 5000) + [LogFile("notes.txt", 10**10, 0.0), LogFile("recovered.mcap", 10**10, 0.0)]
    assert plan_rotation(files, 1e9, RotationPolicy(keep_newest=0)) == []
    plan = plan_rotation(files, 1e9, RotationPolicy(max_total_bytes=1, max_age_s=1, keep_newest=0))
    assert names(plan) == ["20260701-120000_scenario3_frbfnn-adrc.mcap"]


def test_rotate_logs_on_a_directory(tmp_path):
    now = 100 * DAY
    made = []
    for day, size in ((1, 3000), (50, 3000), (98, 3000), (99, 3000)):
        stem = f"202607{day % 30 + 1:02d}-1{day:05d}_hover_adrc"
        p = tmp_path / f"{stem}.mcap"
        p.write_bytes(b"\0" * size)
        os.utime(p, (day * DAY, day * DAY))
        made.append(p.name)
    (tmp_path / "README").write_text("keep me")
    res = rotate_logs(tmp_path, RotationPolicy(max_total_bytes=7000, max_age_s=60 * DAY, keep_newest=1), now=now)
    # day 1 is over 60 days old; then 9000 B > 7000 B: day 50 goes too
    assert sorted(res.deleted) == sorted(made[:2]) and res.freed_bytes == 6000 and not res.errors
    assert sorted(os.listdir(tmp_path)) == sorted(made[2:] + ["README"])
    assert "deleted 2 files" in res.summary()
    assert rotate_logs(tmp_path / "missing", RotationPolicy(max_total_bytes=1)).deleted == []


def test_policy_from_config_units():
    p = RotationPolicy.from_config(RotationSettings(max_total_mb=8000.0, max_age_days=180.0,
                                                    min_free_mb=1000.0, keep_newest=3))
    assert p == RotationPolicy(8000 * MB, 180 * DAY, 3, 1000 * MB)
