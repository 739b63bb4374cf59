"""Figures of a planning run and of the random-start study (matplotlib,
Agg backend: files only, no display).

- ``phase_space.png``: per joint, thetadot against theta of the initial and
  the optimised trajectory; crossings (interior axis points) marked, and the
  control vertices of phase-space trajectories;
- ``time_history.png``: joint angles, and motor currents (the single-link
  arm: joint torque), against time, initial and optimised;
- ``passes.png``: energy after every pass (or level, temperature,
  generation), inadmissible ones marked;
- ``random_starts.png``: final-energy histograms per method.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from planner.trajectory import integration_samples

__all__ = ["current_trace", "plan_figures", "study_figure"]


def _samples(traj, n: int = 801):
    return traj.sample(np.linspace(0.0, traj.duration, n))


def current_trace(problem, traj) -> tuple[np.ndarray, np.ndarray, str]:
    """(t, values (N, J), label) of the motor currents along a trajectory
    (inverse dynamics: the drive model's; closed loop: the simulated
    amplifiers'); the single-link arm has no motor: its joint torque."""
    model = problem.energy_model()
    kind = problem.energy.model
    if kind == "closed-loop":
        run = model.run_setpoints(model.cycle_setpoints(traj))
        return run.t, run.current, "armature current (A)"

    s = integration_samples(traj, model.samples)
    if kind == "single-link":
        return s.t, model.arm.inertia * s.qdd[:, :1], "joint torque (N m)"
    tau = model.joint_torques(s.q, s.qd, s.qdd)
    return s.t, model.drives.run(s.t, s.qd, s.qdd, tau).current, "armature current (A)"


def _axis_points(traj, j):
    """Interior axis points of joint j: crossing vertices of a phase-space
    trajectory, velocity sign changes of a time-domain one."""
    curves = getattr(traj, "curves", None)
    if curves is not None:
        c = curves[j]
        v = getattr(c, "stages", None)
        if v is None:
            v = c.vertices[c.user_index] if c.user_index.size else c.vertices
        inner = v[1:-1]
        return inner[inner[:, 1] == 0.0, 0]
    s = _samples(traj, 2001)
    qd = s.qd[:, j]
    k = np.nonzero(np.sign(qd[1:-2]) * np.sign(qd[2:-1]) < 0)[0] + 1
    return s.q[k, j]


def plan_figures(problem, result, directory) -> list[str]:
    """Write the run's figures into ``directory``; returns their paths."""
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = result.initial_trajectory
    if start is None:
        start = problem.initial_time_domain()
    final = result.trajectory
    J = problem.n_joints
    paths = []

    fig, axes = plt.subplots(1, J, figsize=(4.2 * J, 3.6), squeeze=False)
    for j in range(J):
        ax = axes[0, j]
        for traj, style, color, label in ((start, "--", "C0", "initial"),
                                          (final, "-", "C1", "optimised")):
            s = _samples(traj)
            ax.plot(s.q[:, j], s.qd[:, j], style, color=color, label=label)
            cross = _axis_points(traj, j)
            ax.plot(cross, np.zeros_like(cross), "o", mfc="none", color=color, ms=8,
                    label=f"crossing ({label})" if cross.size else None)
            curves = getattr(traj, "curves", None)
            stages = getattr(curves[j], "stages", None) if curves is not None else None
            if stages is not None:
                ax.plot(stages[:, 0], stages[:, 1], ":.", color=color, alpha=0.6,
                        label=f"stages ({label})")
        ax.axhline(0.0, color="0.7", lw=0.8)
        ax.set_xlabel(f"theta {j + 1} (rad)")
        ax.set_ylabel(f"thetadot {j + 1} (rad/s)")
        ax.set_title(f"joint {j + 1}")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{problem.name}, {result.method}: phase space")
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "phase_space.png"))

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=False)
    for traj, style, label in ((start, "--", "initial"), (final, "-", "optimised")):
        s = _samples(traj)
        for j in range(J):
            a1.plot(s.t, s.q[:, j], style, color=f"C{j}", label=f"{label}, joint {j + 1}")
        t, i, ylabel = current_trace(problem, traj)
        for j in range(i.shape[1]):
            a2.plot(t, i[:, j], style, color=f"C{j}", label=f"{label}, joint {j + 1}")
    a1.set_ylabel("joint angle (rad)")
    a2.set_ylabel(ylabel)
    a2.set_xlabel("time (s)")
    a1.legend(fontsize=7, ncol=2)
    fig.suptitle(f"{problem.name}, {result.method}: time history")
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "time_history.png"))

    fig, ax = plt.subplots(figsize=(7, 4))
    limit = problem.penalties.inadmissible_cost
    # pass 0: the start
    first = result.initial.result.energy_J if problem.objective == "energy" else None
    rows = [{"energy_J": first, "cost": result.initial.cost}] + list(result.passes)
    xs = np.arange(len(rows))
    energy = np.array([p.get("energy_J") if p.get("energy_J") is not None else p["cost"]
                       for p in rows], float)
    bad = np.array([p["cost"] >= limit for p in rows], bool)
    if xs.size:
        ax.plot(xs[~bad], energy[~bad], "o-", label="admissible")
        if bad.any():
            ax.plot(xs[bad], energy[bad], "x", color="r", label="inadmissible (barrier)")
        ax.legend(fontsize=8)
    ax.set_xlabel("pass" + (" (one per joint in phase space)" if any(
        "joint" in p for p in result.passes) else ""))
    ax.set_ylabel("energy (J)" if problem.objective == "energy" else "cost")
    ax.set_title(f"{problem.name}, {result.method}: energy per pass")
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "passes.png"))
    return paths


def study_figure(summary: dict, finals: dict, path) -> str:
    """Histograms of the final energies per method of the random-start study."""
    methods = list(finals)
    fig, axes = plt.subplots(len(methods), 1, figsize=(7, 2.4 * len(methods)), squeeze=False,
                             sharex=True)
    values = [np.asarray(finals[m], float) for m in methods]
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(0)
    bins = np.linspace(finite.min(), finite.max(), 31) if finite.size and np.ptp(finite) > 0 \
        else 10
    for ax, m, v in zip(axes[:, 0], methods, values):
        ax.hist(v[np.isfinite(v)], bins=bins)
        st = summary["methods"][m]
        ax.set_title(f"{m}: median {st['median_energy_J']:.4g} J, "
                     f"mean {st['mean_evaluations']:.0f} evaluations", fontsize=9)
        ax.set_ylabel("starts")
    axes[-1, 0].set_xlabel("final energy (J)")
    fig.suptitle(f"{summary['problem']}: {summary['starts']} random starts")
    fig.tight_layout()
    return _save(fig, Path(path))


def _save(fig, path: Path) -> str:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
