"""The analogues of the paper's Figs. 10-21 as PNG (matplotlib, headless Agg), from campaign
records' traces (companion.evaluation.campaign; metrics.scan_flight(trace_hz=...)).

Per scenario, every controller's flight of the lowest seed flown:
- `<scenario>_path.png`: the path seen from above and the height against time, with the reference;
- `<scenario>_angles.png`: roll and pitch against the setpoint, and their errors, against time,
  the fault times marked (dashed).
"""
from __future__ import annotations

from pathlib import Path


def _plt():
    import matplotlib
    matplotlib.use("Agg")            # headless: no display on a companion computer or in CI
    import matplotlib.pyplot as plt
    return plt


def _first_seed_per_controller(records: list, scenario: str) -> list:
    best: dict = {}
    for r in records:
        if (r["scenario"] != scenario or r.get("error") or not r.get("trace")
                or r.get("group", "campaign") != "campaign"):
            continue
        if r["controller"] not in best or r["seed"] < best[r["controller"]]["seed"]:
            best[r["controller"]] = r
    return list(best.values())


def _faults(ax, times) -> None:
    for i, t in enumerate(times):
        ax.axvline(t, color="0.4", linestyle="--", linewidth=0.8, label="fault" if i == 0 else None)


def _arr(tr, key):
    return [float("nan") if v is None else v for v in tr[key]]


def scenario_figures(records: list, out_dir, scenario: str) -> list:
    """Write the two figures of one scenario; their paths ([] if no flight has a trace)."""
    rs = _first_seed_per_controller(records, scenario)
    if not rs:
        return []
    plt = _plt()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    faults = rs[0].get("metrics", {}).get("fault_times_s", [])
    seed = min(r["seed"] for r in rs)
    paths = []

    fig, (top, alt) = plt.subplots(1, 2, figsize=(11, 4.5))
    ref = rs[0]["trace"]
    top.plot(_arr(ref, "y_d"), _arr(ref, "x_d"), "k--", linewidth=1, label="reference")
    alt.plot(ref["t"], [-z if z is not None else float("nan") for z in ref["z_d"]], "k--",
             linewidth=1, label="reference")
    for r in rs:
        tr = r["trace"]
        top.plot(_arr(tr, "y"), _arr(tr, "x"), linewidth=1, label=r["controller"])
        alt.plot(tr["t"], [-z if z is not None else float("nan") for z in tr["z"]], linewidth=1,
                 label=r["controller"])
    top.set(xlabel="east y, m", ylabel="north x, m", title=f"{scenario}: path from above")
    top.set_aspect("equal", adjustable="datalim")
    _faults(alt, faults)
    alt.set(xlabel="time, s", ylabel="height -z, m", title=f"{scenario}: height (seed {seed})")
    paths.append(_save(plt, fig, (top, alt), out_dir / f"{scenario}_path.png"))

    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for col, axis in enumerate(("roll", "pitch")):
        ang, err = axes[0][col], axes[1][col]
        ang.plot(ref["t"], _arr(ref, f"{axis}_d_deg"), "k--", linewidth=1, label=f"{axis} setpoint "
                                                                                 f"({rs[0]['controller']})")
        for r in rs:
            tr = r["trace"]
            ang.plot(tr["t"], _arr(tr, f"{axis}_deg"), linewidth=1, label=r["controller"])
            err.plot(tr["t"], _arr(tr, f"{axis}_err_deg"), linewidth=1, label=r["controller"])
        for ax in (ang, err):
            _faults(ax, faults)
        ang.set(ylabel=f"{axis}, deg", title=f"{scenario}: {axis} (seed {seed})")
        err.set(xlabel="time, s", ylabel=f"{axis} error (setpoint - state), deg")
    paths.append(_save(plt, fig, [ax for row in axes for ax in row], out_dir / f"{scenario}_angles.png"))
    return paths


def _save(plt, fig, axes, path: Path) -> Path:
    for ax in axes:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def campaign_figures(records: list, out_dir) -> list:
    """Both figures for every scenario in the records (first-seen order)."""
    seen = []
    for r in records:
        if r.get("group", "campaign") == "campaign" and r["scenario"] not in seen:
            seen.append(r["scenario"])
    paths = []
    for sc in seen:
        paths += scenario_figures(records, out_dir, sc)
    return paths
