"""Training report figures, analogues of the paper's Figs. 7-9 (PNG, matplotlib headless):
  fig7_mse_<set>.png         test MSE against epoch, per axis, FRBFNN and RBFNN at the paper's
                             step and at their best steps (epoch 0 = untrained);
  fig8_prediction_<set>.png  network output against the target over the first test segments;
  fig9_error_<set>.png       the prediction error over the same samples.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

AXES = ("roll", "pitch", "yaw")
N_SHOW = 1500          # test samples drawn in Figs. 8-9


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _curve(per_epoch, axis: int) -> list:
    """One axis' MSE per epoch; a diverged epoch (None in the JSON) is a gap."""
    return [np.nan if e[axis] is None else e[axis] for e in per_epoch]


def _shown(res) -> list:
    names = [res["paper"]["frbfnn"], res["paper"]["rbfnn"]] + [b for b in res["best"].values() if b]
    return list(dict.fromkeys(names))


def write_report(out: Path, doc: dict, results: dict) -> list[Path]:
    """The three figures per input set; returns their paths."""
    plt = _plt()
    paths = []
    for iset, (res, bank, phi, (train, test, seg), ds) in results.items():
        names = _shown(res)
        # Fig. 7: MSE curves
        fig, axs = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
        for a, ax in enumerate(axs):
            for name in names:
                v = res["variants"][name]
                ax.plot(range(len(v["test_mse"])), _curve(v["test_mse"], a), marker="o", ms=3,
                        label=f"{name} test")
                ax.plot(range(len(v["train_mse"])), _curve(v["train_mse"], a), ls=":", lw=1,
                        color=ax.lines[-1].get_color())
            ax.set_yscale("log")
            ax.set_title(f"{AXES[a]}: MSE (solid test, dotted train)")
            ax.set_xlabel("epoch")
            ax.set_ylabel("MSE, (rad/s$^2$)$^2$")
            ax.grid(True, which="both", alpha=0.3)
        axs[0].legend(fontsize=7)
        fig.suptitle(f"Fig. 7 analogue: training MSE, {iset} inputs, target {ds.target}")
        p = out / f"fig7_mse_{iset}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
        # Figs. 8-9: prediction and error on the first test samples
        idx = np.flatnonzero(test)[:N_SHOW]
        pred = bank.predict(phi[idx])                 # (V, n, A)
        rule_names = [r.name for r in bank.rules]
        for fig_no, what in ((8, "prediction"), (9, "error")):
            fig, axs = plt.subplots(3, 1, figsize=(12, 8), sharex=True, constrained_layout=True)
            for a, ax in enumerate(axs):
                y = ds.y[idx, a]
                if what == "prediction":
                    ax.plot(y, color="k", lw=1.2, label="target")
                for name in names:
                    g = pred[rule_names.index(name), :, a]
                    ax.plot(g if what == "prediction" else y - g, lw=0.8, label=name)
                ax.set_ylabel(f"{AXES[a]}, rad/s$^2$")
                ax.grid(True, alpha=0.3)
            axs[0].legend(fontsize=7, ncol=5)
            axs[-1].set_xlabel("test sample (test segments back to back)")
            fig.suptitle(f"Fig. {fig_no} analogue: {'network output against target' if what == 'prediction' else 'prediction error (target - output)'}, "
                         f"{iset} inputs")
            p = out / f"fig{fig_no}_{what}_{iset}.png"
            fig.savefig(p, dpi=110)
            plt.close(fig)
            paths.append(p)
    return paths
