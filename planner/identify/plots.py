"""Figures of an identification (PNG, Agg backend), like the original's
comparisons of robot and model currents (its Figures 4.24-4.29): per
excitation run, the moving joint's current monitor against time, with the
current the nominal model gives for the measured motion (before the fit) and
the identified model's (after), at the samples the fit used (its motor
sliding); and ``residuals.png``, the fitted residual against motor speed
per joint. The held-out run gets its figure too (``currents-<name>.png``,
the identified model's prediction of a run it was not fitted to), and every
figure's title carries the verdict when the fit does not hold.
"""

from __future__ import annotations

import textwrap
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
    held = ident.held_out
    mark = "" if held.fit_ok else "\n" + "\n".join(textwrap.wrap(held.verdict(), 110))
    runs = [read_measured(rec, name) for name, rec in zip(ident.excitations, ident.recordings)]
    figures = [(name, run, s, s["run"] == r, f"excitation {name}")
               for r, (name, run) in enumerate(zip(ident.excitations, runs))]
    if held.samples:
        hs = dict(held.samples)
        hs["model_before_A"] = np.full(len(hs["sample"]), np.nan)
        figures.append((held.name, read_measured(ident.held_out_recording, held.name), hs,
                        np.ones(len(hs["sample"]), bool), f"held-out run {held.name}"))
    for name, run, s_run, mine, title in figures:
        if not mine.any():
            continue
        j = (held.worst_joint - 1 if title.startswith("held-out")
             else int(np.bincount(s_run["joint"][mine], minlength=3).argmax()))
        sel = mine & (s_run["joint"] == j)
        t = run.t[s_run["sample"][sel]] - run.t[0]
        fig, ax = plt.subplots(figsize=(10, 4.2))
        ax.plot(run.t - run.t[0], run.current[:, j], color="0.55", lw=0.8,
                label=f"measured (current monitor {j + 1})")
        if np.isfinite(s_run["model_before_A"][sel]).any():
            ax.plot(t, s_run["model_before_A"][sel], ".", ms=2.0, color="tab:red",
                    label="nominal model, measured motion")
        ax.plot(t, s_run["model_after_A"][sel], ".", ms=2.0, color="tab:blue",
                label="identified model, measured motion")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"motor current, joint {j + 1} (A)")
        ax.set_title(f"{title}: measured against model currents{mark}", fontsize=9 if mark else 11,
                     color="black" if not mark else "tab:red")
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
    fig.suptitle("fit residual per current monitor (every fifth equation)" + mark,
                 color="black" if not mark else "tab:red")
    p = out / "residuals.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths
