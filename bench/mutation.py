"""Mutation score per module, with mutmut 3 (issue 12).

    python bench/mutation.py                         # every module in MODULES
    python bench/mutation.py --module companion/control/eso.py --module ladrc
    python bench/mutation.py --max-mutants 40        # a fixed, seeded sample per module
    python bench/mutation.py --json out.json
    python bench/mutation.py --module attitude --survivors-of bench/mutation_results.json
                                                     # re-run only the survivors of an earlier run

For each module, mutmut is run with `only_mutate` narrowed to that file and the
test selection narrowed to the fast unit-test files that cover it (MODULES
below), so a mutant never runs an end-to-end flight. The mutants, mutmut's
stats and its cache live in ./mutants/ (git-ignored). The score is
killed / (all mutants); a mutant that no selected test reaches counts as a
survivor, because for our purposes it is one. Survivors are printed as
file:line, the original line and the mutated line, and all of it is written to
JSON (bench/mutation_results.json by default).

Not run by the normal test suite: it takes minutes per module. Run it before
stopping whenever core code changed. Equivalent survivors (mutants that cannot
change behaviour) are listed in docs/testing.md with the reason.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_CLI_DOCS = [f"tests/test_cli_docs.py::{t}" for t in (
    "test_the_checker_finds_commands_and_catches_a_bad_one", "test_every_documented_command_parses",
    "test_duration_zero_is_the_whole_mission_as_in_the_config", "test_help_is_an_overview_with_the_main_job",
    "test_a_scenario_file_names_the_log_after_its_own_name", "test_status_line_on_a_terminal_only")]

# module -> unit-test files that cover it (never the e2e flights).
MODULES: dict[str, list[str]] = {
    # companion pure cores
    "companion/control/eso.py": ["tests/test_control_eso.py", "tests/test_control_attitude.py"],
    "companion/control/ladrc.py": ["tests/test_control_eso.py", "tests/test_control_ground.py"],
    "companion/control/output.py": ["tests/test_control_output.py"],
    "companion/control/position.py": ["tests/test_control_position.py"],
    "companion/control/attitude.py": ["tests/test_control_attitude.py", "tests/test_control_eso.py",
                                      "tests/test_control_applied_torque.py"],
    "companion/control/frbfnn.py": ["tests/test_control_frbfnn.py"],
    "companion/control/ground.py": ["tests/test_control_ground.py"],
    "companion/control/applied_torque.py": ["tests/test_control_applied_torque.py"],
    "companion/control/mission.py": ["tests/test_control_mission.py", "tests/test_control_position.py",
                                     "tests/test_control_ground.py"],
    # plant pure cores
    "sitl_plant/autopilot/mixer.py": ["tests/test_autopilot_mixer.py"],
    "sitl_plant/autopilot/allocation.py": ["tests/test_autopilot_allocation.py"],
    "sitl_plant/autopilot/failure_detector.py": ["tests/test_autopilot_allocation.py"],
    "sitl_plant/autopilot/attitude_control.py": ["tests/test_autopilot_control.py"],
    "sitl_plant/autopilot/setpoints.py": ["tests/test_autopilot_setpoints.py"],
    "sitl_plant/motors.py": ["tests/test_plant_motors.py", "tests/test_plant_dynamics.py"],
    "sitl_plant/dynamics.py": ["tests/test_plant_dynamics.py", "tests/test_plant_coupled.py"],
    "sitl_plant/faults.py": ["tests/test_plant_faults.py"],
    "sitl_plant/slosh.py": ["tests/test_plant_slosh.py", "tests/test_plant_coupled.py"],
    "sitl_plant/sensors.py": ["tests/test_plant_sensors.py"],
    "companion/link_decode.py": ["tests/test_link_decode.py"],
    # shells
    "companion/link.py": ["tests/test_link.py", "tests/test_link_validation.py", "tests/test_link_loop.py",
                          "tests/test_link_handlers.py", "tests/test_serial_connect.py", "tests/test_spin_wait.py"],
    "companion/flight_tick.py": ["tests/test_flight_tick.py"],
    "companion/loop.py": ["tests/test_link_loop.py", "tests/test_loop_step.py", "tests/test_spin_wait.py"],
    "companion/sequencers.py": ["tests/test_loop_sequencer_shell.py"],
    "companion/offboard_sequence.py": ["tests/test_offboard_sequence.py"],
    # the wire both programs share
    "mavwire/spin_wait.py": ["tests/test_spin_wait.py"],
    "mavwire/datagram.py": ["tests/test_datagram.py"],
    "mavwire/signing.py": ["tests/test_signing.py", "tests/test_link_handlers.py", "tests/test_endpoint_handling.py"],
    "sitl_plant/autopilot/endpoint.py": ["tests/test_endpoint_link.py", "tests/test_endpoint_handling.py",
                                         "tests/test_endpoint_command_timing.py"],
    "companion/flightlog/reader.py": ["tests/test_flightlog_reader.py", "tests/test_flightlog_crash.py"],
    "companion/flightlog/writer.py": ["tests/test_flightlog_writer.py", "tests/test_flightlog_reader.py",
                                      "tests/test_flightlog_crash.py",
                                      "tests/test_flightlog_recover.py::test_disk_full_stops_the_log_once_and_the_loop_keeps_stepping"],
    "companion/flightlog/writer_process.py": ["tests/test_flightlog_writer_process.py", "tests/test_flightlog_writer.py",
                                              "tests/test_flightlog_crash.py"],
    "companion/flightlog/tick_encoding.py": ["tests/test_flightlog_tick_encoding.py", "tests/test_flightlog_writer.py",
                                             "tests/test_flightlog_protobuf.py"],
    "companion/flightlog/ring.py": ["tests/test_flightlog_ring.py", "tests/test_flightlog_writer.py",
                                    "tests/test_flightlog_crash.py"],
    "companion/flightlog/protobuf_dict.py": ["tests/test_flightlog_protobuf_dict.py", "tests/test_flightlog_protobuf.py",
                                             "tests/test_flightlog_reader.py"],
    "companion/flightlog/schemas.py": ["tests/test_flightlog_schemas.py", "tests/test_flightlog_protobuf.py",
                                       "tests/test_flightlog_writer.py",
                                       "tests/test_flightlog_reader.py"],
    # recover: not the two tests that start `companion` as a process (one flies)
    "companion/flightlog/recover.py": [
        "tests/test_flightlog_recover.py::test_recover_rewrites_a_cut_log_as_a_clean_indexed_mcap",
        "tests/test_flightlog_recover.py::test_recover_of_a_complete_log_keeps_everything",
        "tests/test_flightlog_recover.py::test_recover_refuses_what_is_not_mcap_and_its_own_input",
        "tests/test_flightlog_recover.py::test_logs_recover_cli_one_line_errors",
        *(f"tests/test_flightlog_recover.py::{t}" for t in (
            "test_recovery_accounting_and_summary_by_hand",
            "test_a_log_cut_inside_its_last_chunk_keeps_two_and_sees_three_seconds",
            "test_a_cut_in_a_chunks_fixed_fields_or_a_record_header",
            "test_a_corrupt_chunk_keeps_what_came_before",
            "test_a_complete_hand_made_log_and_an_unwritable_output",
            "test_unchunked_records_and_a_channel_whose_schema_never_arrived",
            "test_a_failure_to_write_the_output_leaves_no_part_file"))],
    "companion/config.py": ["tests/test_config.py"],
    "companion/control/params.py": ["tests/test_control_params.py", "tests/test_config.py"],
    "sitl_plant/autopilot/params.py": ["tests/test_autopilot_params.py"],
    "sitl_plant/autopilot/modes.py": ["tests/test_autopilot_modes.py"],
    "sitl_plant/airframe.py": ["tests/test_plant_config.py"],
    "sitl_plant/scenario.py": ["tests/test_plant_config.py"],
    "sitl_plant/config_errors.py": ["tests/test_plant_config.py", "tests/test_autopilot_params.py"],
    # the CLIs' argument handling: the in-process parser / main(argv) tests, never a flight
    # (not test_cli_docs' three tests that run the plant as a process)
    "companion/cli.py": ["tests/test_cli.py", *_CLI_DOCS, "tests/test_service_unit.py",
                         "tests/test_fuzz_user_errors.py::test_companion_cli_bad_input_is_one_line",
                         "tests/test_flightlog_recover.py::test_logs_recover_cli_one_line_errors"],
    "sitl_plant/cli.py": ["tests/test_plant_cli.py", *_CLI_DOCS,
                          "tests/test_fuzz_user_errors.py::test_plant_cli_bad_input_is_one_line"],
}

KILLED = {1, 3, 36, 24, -24, 152, 255, 37, -9, -11}  # mutmut: killed, timeout, type check, crash
SURVIVED = {0}
NO_TESTS = {5, 33}


def resolve(name: str) -> str:
    if name in MODULES:
        return name
    hits = [m for m in MODULES if m.endswith("/" + name) or m.endswith("/" + name + ".py")
            or Path(m).stem == name]
    if len(hits) != 1:
        raise SystemExit(f"unknown or ambiguous module {name!r}; known: {', '.join(MODULES)}")
    return hits[0]


def dotted(module: str) -> str:
    return module[:-3].replace("/", ".")


# ---------------------------------------------------------------- worker (one module, in a child)
def survivors_of(results_json: str, module: str) -> tuple[list[str], int, int]:
    """The survivors of `module` in an earlier results JSON, and that run's killed and total."""
    for r in json.loads(Path(results_json).read_text())["results"]:
        if r.get("module") == module and "survivors" in r:
            return sorted(s["mutant"] for s in r["survivors"]), r["killed"], r["total"]
    raise SystemExit(f"{results_json} has no results for {module}")


def worker(module: str, max_mutants: int | None, seed: int, jobs: int,
           only: list[str] | None = None, tests: list[str] | None = None) -> None:
    os.chdir(ROOT)
    from mutmut import configuration
    cfg = configuration.config()
    cfg.only_mutate = [module]
    # a test file listed but not written yet (a "before" run at an older commit) is left out
    selection = list(tests or MODULES[module])
    cfg.pytest_add_cli_args_test_selection = [t for t in selection if (ROOT / t.split("::")[0]).exists()]
    for t in sorted(set(selection) - set(cfg.pytest_add_cli_args_test_selection)):
        print(f"bench/mutation.py: {t}: no such test file here, left out", flush=True)
    import mutmut.__main__ as mm

    # A file copied unmutated by an earlier run (when it was not in only_mutate)
    # looks up to date to mutmut; remove it so it is mutated afresh.
    for stale in (ROOT / "mutants" / module, ROOT / "mutants" / (module + ".meta"),
                  ROOT / "mutants" / (module + ".spans")):
        stale.unlink(missing_ok=True)

    names: list[str] = [dotted(module) + ".*"]
    if max_mutants is not None or only is not None:
        # Generate first, then pick a fixed seeded sample of this module's mutants.
        from pathlib import Path as _P
        mm.makedirs(_P("mutants"), exist_ok=True)
        mm.copy_src_dir()
        mm.copy_also_copy_files()
        mm.setup_source_paths()
        mm.create_mutants(jobs)
        meta = json.loads((ROOT / "mutants" / (module + ".meta")).read_text())
        keys = sorted(meta["exit_code_by_key"])
        if only is not None:
            keys = [k for k in keys if k in set(only)]
        elif len(keys) > max_mutants:
            keys = sorted(random.Random(seed).sample(keys, max_mutants))
        names = keys
    try:
        mm._run(names, jobs)
    except SystemExit as e:
        if e.code not in (0, None):
            raise


# ---------------------------------------------------------------- report (in the parent)
def diff_function_name(diff: str) -> str | None:
    for ln in diff.splitlines():
        m = re.match(r"[ +-]\s*(?:async\s+)?def (\w+)", ln)
        if m:
            return m.group(1)
    return None


def _line_of(module: str, diff: str, mutant: str = "") -> tuple[int | None, str, str]:
    removed = [ln[1:] for ln in diff.splitlines() if ln.startswith("-") and not ln.startswith("---")]
    added = [ln[1:] for ln in diff.splitlines() if ln.startswith("+") and not ln.startswith("+++")]
    src = (ROOT / module).read_text().splitlines()
    lineno = None
    if removed:
        # the removed line, searched from the def of the mutant's own function (named in the mutant
        # as `x_function` or `xǁClassǁmethod`) inside its class: every class has its own __init__,
        # and a multi-line call's diff context may hold no def ("ǁ" is a letter to `\w`)
        named = re.search(r"(?:ǁ|\.x_)([A-Za-z0-9_]+?)__mutmut_\d+$", mutant)
        fn = named.group(1) if named else diff_function_name(diff)
        cls = re.search(r"xǁ([A-Za-z0-9_]+)ǁ", mutant)
        first = next((i for i, ln in enumerate(src) if cls and re.match(rf"class {cls.group(1)}\b", ln)), 0)
        start = next((i for i in range(first, len(src))
                      if fn and re.match(rf"\s*(async\s+)?def {fn}\b", src[i])), 0)
        target = removed[0].strip()
        for i in range(start, len(src)):
            if src[i].strip() == target:
                lineno = i + 1
                break
    return lineno, " / ".join(r.strip() for r in removed), " / ".join(a.strip() for a in added)


def report(module: str, requested: list[str] | None, tests: list[str] | None = None) -> dict:
    os.chdir(ROOT)
    from mutmut.mutation.diff_apply import get_diff_for_mutant
    meta = json.loads((ROOT / "mutants" / (module + ".meta")).read_text())
    codes: dict[str, int | None] = meta["exit_code_by_key"]
    if requested is not None:
        codes = {k: v for k, v in codes.items() if k in set(requested)}
    killed = [k for k, v in codes.items() if v in KILLED]
    survivors = [k for k, v in codes.items() if v in SURVIVED or v in NO_TESTS]
    other = [k for k, v in codes.items() if k not in killed and k not in survivors]
    rows = []
    for k in sorted(survivors, key=lambda s: (len(s), s)):
        diff = get_diff_for_mutant(k, path=Path(module))
        lineno, before, after = _line_of(module, diff, k)
        rows.append({"mutant": k, "line": lineno, "before": before, "after": after,
                     "status": "no tests" if codes[k] in NO_TESTS else "survived"})
    total = len(killed) + len(survivors)
    return {"module": module, "tests": tests or MODULES[module], "total": total, "killed": len(killed),
            "survived": len(survivors), "not_checked": len(other),
            "score": (len(killed) / total) if total else None, "survivors": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--module", action="append", help="module path or name (repeatable); default: all")
    ap.add_argument("--max-mutants", type=int, help="fixed seeded sample of at most N mutants per module")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--survivors-of", metavar="JSON",
                    help="re-run only the survivors listed for the module in an earlier results JSON "
                         "(the source must be unchanged since; the score printed adds that run's kills)")
    ap.add_argument("--tests", action="append", metavar="FILE",
                    help="run these test files (repeatable) instead of the module's MODULES entry "
                         "(e.g. only the fastest file, for the CI sample in tests/test_mutation_sample.py)")
    ap.add_argument("--json", default=str(ROOT / "bench" / "mutation_results.json"))
    ap.add_argument("--_worker", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)

    if a._worker:
        only = survivors_of(a.survivors_of, a._worker)[0] if a.survivors_of else None
        worker(a._worker, a.max_mutants, a.seed, a.jobs, only, a.tests)
        return 0

    modules = [resolve(m) for m in a.module] if a.module else list(MODULES)
    results = []
    for module in modules:
        t0 = time.monotonic()
        log = ROOT / "mutants" / (Path(module).name + ".log")
        log.parent.mkdir(exist_ok=True)
        cmd = [sys.executable, str(Path(__file__).resolve()), "--_worker", module,
               "--seed", str(a.seed), "--jobs", str(a.jobs)]
        if a.max_mutants is not None:
            cmd += ["--max-mutants", str(a.max_mutants)]
        if a.survivors_of:
            cmd += ["--survivors-of", str(Path(a.survivors_of).resolve())]
        for t in a.tests or ():
            cmd += ["--tests", t]
        with open(log, "w") as fh:
            rc = subprocess.call(cmd, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT)
        if rc != 0:
            print(f"{module}: mutmut failed (exit {rc}); see {log}")
            results.append({"module": module, "error": f"exit {rc}", "log": str(log)})
            continue
        requested = None
        earlier = survivors_of(a.survivors_of, module) if a.survivors_of else None
        if earlier is not None:
            requested = earlier[0]
        elif a.max_mutants is not None:
            # the sample is what the worker ran: read it back from the same seed
            meta = json.loads((ROOT / "mutants" / (module + ".meta")).read_text())
            keys = sorted(meta["exit_code_by_key"])
            requested = sorted(random.Random(a.seed).sample(keys, a.max_mutants)) \
                if len(keys) > a.max_mutants else keys
        r = report(module, requested, a.tests)
        if earlier is not None:
            # the earlier run's kills stand (same source): score over its whole set of mutants
            r["rerun"] = {"mutants": r["total"], "killed": r["killed"]}
            r["killed"] += earlier[1]
            r["total"] = earlier[2]
            r["score"] = r["killed"] / r["total"] if r["total"] else None
        r["seconds"] = round(time.monotonic() - t0, 1)
        results.append(r)
        score = f"{100 * r['score']:.1f} %" if r["score"] is not None else "n/a"
        rerun = (f"; re-ran the earlier {r['rerun']['mutants']} survivors, {r['rerun']['killed']} now killed"
                 if "rerun" in r else "")
        print(f"{module}: {r['killed']}/{r['total']} killed = {score} ({r['seconds']} s{rerun})")
        for s in r["survivors"]:
            print(f"  {module}:{s['line']}  {s['before']}  ->  {s['after']}"
                  + ("  [no test reaches it]" if s["status"] == "no tests" else ""))
    Path(a.json).write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "results": results}, indent=1))
    print(f"\nwrote {a.json}")
    print("\nmodule                                     killed/total  score")
    for r in results:
        if "error" in r:
            print(f"{r['module']:<42} error")
        else:
            print(f"{r['module']:<42} {r['killed']:>5}/{r['total']:<5}  "
                  f"{100 * r['score']:.1f} %" if r["score"] is not None else f"{r['module']:<42} n/a")
    return 0


if __name__ == "__main__":
    sys.exit(main())
