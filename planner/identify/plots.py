"""Figures of an identification (PNG, Agg backend), like the original's
comparisons of robot and model currents (its Figures 4.24-4.29): per
excitation run, the moving joint's current monitor against time, with the
current the nominal model gives for the measured motion (before the fit) and
the identified model's (after), at the samples the fit used (its motor
sliding); and ``residuals.png``, the fitted residual against motor speed
per joint.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.identify.measured import read_measured

__all__ = ["identification_plots"]


def identification_plots(ident, out_dir) -> list[Path]:
    import matplotlib   # optional start-up cost (matplotlib ~1.6 s): only --plot draws

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = ident.fit.samples
    paths = []
    runs = [read_measured(rec, name) for name, rec in zip(ident.excitations, ident.recordings)]
    for r, (name, run) in enumerate(zip(ident.excitations, runs)):
        mine = s["run"] == r
        if not mine.any():
            continue
        j = int(np.bincount(s["joint"][mine], minlength=3).argmax())
        sel = mine & (s["joint"] == j)
        t = run.t[s["sample"][sel]] - run.t[0]
        fig, ax = plt.subplots(figsize=(10, 4.2))
        ax.plot(run.t - run.t[0], run.current[:, j], color="0.55", lw=0.8,
                label=f"measured (current monitor {j + 1})")
        ax.plot(t, s["model_before_A"][sel], ".", ms=2.0, color="tab:red",
                label="nominal model, measured motion")
        ax.plot(t, s["model_after_A"][sel], ".", ms=2.0, color="tab:blue",
                label="identified model, measured motion")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"motor current, joint {j + 1} (A)")
        ax.set_title(f"excitation {name}: measured against model currents")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        p = out / f"currents-{name}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
    for j, ax in enumerate(axes):
        sel = s["joint"] == j
        w = np.array([runs[r].omega[k, j]
                      for r, k in zip(s["run"][sel][::5], s["sample"][sel][::5])])
        res = (s["current_A"] - s["model_after_A"])[sel][::5]
        ax.plot(w, 1000.0 * res, ".", ms=1.5)
        ax.set_xlabel(f"motor speed {j + 1} (rad/s)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("residual (mA)")
    fig.suptitle("fit residual per current monitor (every fifth equation)")
    p = out / "residuals.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths
