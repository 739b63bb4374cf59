"""Figures of the report, from what the emulated robot measured (PNG, the
Agg backend: no display needed):

- ``energy.png``: model and measured energy per row;
- ``joints.png``: joint angles the controller measured, per row;
- ``phase.png``: joint velocity (tachometers through the transmission)
  against joint angle, per joint and row - the phase-space view;
- ``currents.png``: motor currents from the current monitors;
- ``energy_time.png``: measured energy accumulated over the move.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.linalg as la

from planner.drive_model import supply_power
from planner.validation.measurement import Scaling

__all__ = ["report_plots"]


def _series(v):
    """(t s, q (n,3)) of the cycles, (t s, current, omega, joint speed) of the
    samples, cumulative energy - inside the row's window, t from its start."""
    ex = v.execution
    d = ex.data
    s = Scaling.for_robot("v15")
    c = d.cycles
    inside = (c.t_ms >= ex.t_from_ms) & (c.t_ms < ex.t_to_ms)
    tc = (c.t_ms[inside] - ex.t_from_ms) / 1000.0
    w, weights = d.samples.in_window(ex.t_from_ms, ex.t_to_ms)
    ts = (w.t_ms - ex.t_from_ms) / 1000.0
    i = s.current(w.current_code)
    om = s.speed(w.tach_code)

    T = la.inv(s.joint_to_motor)
    qd = om @ T.T
    p = supply_power(i, om, s.K_m, s.R).sum(axis=1)
    e = np.cumsum(p * weights)
    return tc, c.q[inside], ts, i, qd, e


def report_plots(report, out_dir) -> list[Path]:
    import matplotlib   # optional start-up cost (matplotlib ~1.6 s): only --plot draws

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = report.rows()
    labels = [r["trajectory"] for r in rows]
    series = [(_series(v) if v is not None else None) for v in report.validations]
    files = []

    fig, ax = plt.subplots(figsize=(8, 4.5))
    x = np.arange(len(rows))
    model = [r["model_energy_J"] or 0.0 for r in rows]
    meas = [r["measured_energy_J"] or 0.0 for r in rows]
    ax.bar(x - 0.2, model, 0.4, label="model (planner)")
    ax.bar(x + 0.2, meas, 0.4, label="measured (emulated robot, RTI-600)")
    for k in range(len(rows)):
        ax.text(x[k] - 0.2, model[k], f"{model[k]:.0f}", ha="center", va="bottom", fontsize=8)
        ax.text(x[k] + 0.2, meas[k], f"{meas[k]:.0f}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("energy (J)")
    ax.set_title(f"V15 pick and place, 20 s (truth {report.truth})")
    ax.legend()
    fig.tight_layout()
    files.append(out / "energy.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    def per_joint(name, title, ylabel, pick, xlabel="t (s)"):
        fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=xlabel == "t (s)")
        for j, ax in enumerate(axes):
            for lab, s in zip(labels, series):
                if s is None:
                    continue
                xs, ys = pick(s, j)
                ax.plot(xs, ys, label=lab, lw=1.0)
            ax.set_ylabel(ylabel.format(j=j + 1))
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel(xlabel)
        axes[0].legend(fontsize=7)
        axes[0].set_title(title)
        fig.tight_layout()
        files.append(out / name)
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)

    per_joint("joints.png", "joint angles measured by the controller", "q{j} (rad)",
              lambda s, j: (s[0], s[1][:, j]))
    per_joint("currents.png", "motor currents (current monitors)", "i{j} (A)",
              lambda s, j: (s[2], s[3][:, j]))

    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for j, ax in enumerate(axes):
        for lab, s in zip(labels, series):
            if s is None:
                continue
            n = min(len(s[0]), len(s[2]))
            q = np.array([np.interp(t, s[0], s[1][:, j]) for t in s[2][:n]])
            ax.plot(q, s[4][:n, j], label=lab, lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel(f"q{j + 1} (rad)")
        ax.set_ylabel(f"dq{j + 1}/dt (rad/s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("phase space: joint velocity (tachometers) against joint angle")
    fig.tight_layout()
    files.append(out / "phase.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for lab, s in zip(labels, series):
        if s is not None:
            ax.plot(s[2], s[5], label=lab)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("measured energy (J)")
    ax.set_title("energy consumed over the move (RTI-600 measurement)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    files.append(out / "energy_time.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files
