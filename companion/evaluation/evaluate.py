"""`companion evaluate` as a library: plan, fly (local pool or Ray), write the results.

    summary = evaluate(cfg, out_dir, config_file=..., overrides=..., envelope=False)

Writes into out_dir: flights/<hash>.json (one record per flight), logs/<hash>/*.mcap,
results.md and results.json (mean ± std over seeds, per-flight metrics, failures), figures/
(companion.evaluation.figures) and, with envelope, envelope.md / envelope.json and the case
scenarios under scenarios/. Returns an EvaluateSummary; the CLI prints its text.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from .campaign import campaign_plan, run_campaign
from companion.flight import FlightSetupError

from .envelope import envelope_markdown, envelope_plan, envelope_rows, feasibility, scenario_problem
from .figures import campaign_figures
from .results import (aggregate, failures_text, logs_stopped_text, markdown_table, max_touchdown_text,
                      per_flight)


@dataclasses.dataclass
class EvaluateSummary:
    text: str
    records: list
    failures: int
    files: list


def check_scenarios(scenarios) -> None:
    """Every scenario of a campaign read by the plant before anything flies: FlightSetupError with
    the plant's own line for the first it refuses (a typo used to fly, and fail, every flight)."""
    for name in dict.fromkeys(scenarios):
        problem = scenario_problem(name)
        if problem is not None:
            raise FlightSetupError(f"scenario {name!r}: {problem}; nothing was flown")


def evaluate(cfg, out_dir, *, config_file=None, overrides=None, scenarios=None, controllers=None,
             seeds=None, workers=None, ray_address=None, envelope=False, progress=True,
             stream=None, command: str = "") -> EvaluateSummary:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if envelope:
        plan = envelope_plan(cfg, out_dir, config_file=config_file, overrides=overrides,
                             controllers=controllers)
    else:
        plan = campaign_plan(cfg, config_file=config_file, overrides=overrides,
                             scenarios=scenarios, controllers=controllers, seeds=seeds)
        check_scenarios(s.scenario for s in plan)
    res = run_campaign(plan, out_dir, workers=workers, ray_address=ray_address,
                       progress=progress, stream=stream)
    recs = res.records
    files = []
    back = (f"{res.read_back} read from a log left without a record or with older metrics, "
            if res.read_back else "")
    head = (f"{len(plan)} flights: {res.flown} flown now, {back}{res.resumed} from earlier runs, "
            f"{len(res.failures)} could not be flown; {res.wall_s:.0f} s wall")
    td = max_touchdown_text(recs)
    if td:
        head += f"\n{td}"
    fails = failures_text(recs)
    stopped = logs_stopped_text(recs)          # flights counted with the loop's own record
    if envelope:
        feas = {}
        for s in plan:
            if s.case not in feas:
                feas[s.case] = feasibility(s.scenario)
        rows = envelope_rows(recs, feas)
        table = envelope_markdown(rows)
        md = out_dir / "envelope.md"
        js = out_dir / "envelope.json"
        md.write_text(f"{table}\n\n{head}\n" + (f"\nNot flown:\n{fails}\n" if fails else "")
                      + (f"\nLogs stopped early:\n{stopped}\n" if stopped else "")
                      + (f"\nCommand: `{command}`\n" if command else ""))
        js.write_text(json.dumps({"rows": rows, "feasibility": [
            {"motors": m, "alpha": a, "payload_kg": kg, **f} for (m, a, kg), f in feas.items()],
            "flights": per_flight(recs)}, indent=1, default=str))
        files += [md, js]
    else:
        rows = aggregate(recs)
        table = markdown_table(rows)
        md = out_dir / "results.md"
        js = out_dir / "results.json"
        md.write_text(f"{table}\n\n{head}\n" + (f"\nNot flown:\n{fails}\n" if fails else "")
                      + (f"\nLogs stopped early:\n{stopped}\n" if stopped else "")
                      + (f"\nCommand: `{command}`\n" if command else ""))
        js.write_text(json.dumps({"rows": rows, "flights": per_flight(recs), "command": command},
                                 indent=1))
        files += [md, js]
        files += campaign_figures(recs, out_dir / "figures")
    text = "\n".join([table, "", head] + ([f"not flown:\n{fails}"] if fails else [])
                     + ["written: " + ", ".join(str(f) for f in files)])
    return EvaluateSummary(text, recs, len(res.failures), files)
