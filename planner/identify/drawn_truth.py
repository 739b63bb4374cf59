"""Random truths across the whole structure the fit estimates, written in
robots.toml's truth format (docs/validation.md), for the studies of the
identification (benchmarks/bench_identify.py, the tests): every link's
mass +-20 %, mass centres +-2 cm on every axis, inertias about the mass
centre +-30 % (each principal figure; drawn again until the triangle
inequalities hold), rotor inertias +-20 %, friction 0.5-3 times the improved
model's figures, the base or the improved friction model; with
``motor_constants`` also the motor constants +-8 % (a drive's whole torque
balance scales with its motor constant, which current and motion cannot
tell from the mechanism's parameters: docs/identification.md, "What cannot
be identified").

>>> t = drawn_truth(1)
>>> t["mass"][2] != 39.9 and 'base = "v15"' in truth_text(t)
True
"""

from __future__ import annotations

import numpy as np

from robot_model.parameters import load_robot

__all__ = ["drawn_truth", "robot_figures", "truth_text"]


def _consistent(six) -> bool:
    a, b, c = six[:3]
    return a > 0 and b > 0 and c > 0 and a + b > c and b + c > a and a + c > b


def drawn_truth(seed: int, base: str = "v15", motor_constants: bool = False) -> dict:
    """The drawn figures (see the module text) of ``base``."""
    rng = np.random.default_rng(seed)
    r = load_robot(base)
    links = r.links
    mass = links.mass * rng.uniform(0.8, 1.2, 3)
    com = links.com + rng.uniform(-0.02, 0.02, (3, 3))
    inertia = []
    for six in links.inertia:
        while True:
            s = np.asarray(six, float).copy()
            s[:3] *= rng.uniform(0.7, 1.3, 3)
            if _consistent(s):
                break
        inertia.append(s)
    f = r.friction
    improved = bool(rng.integers(0, 2))
    K_m = np.asarray(r.drives.K_m, float) * rng.uniform(0.92, 1.08, 3)
    return {"seed": seed, "mass": mass, "com": com, "inertia": np.array(inertia),
            "K_m": K_m if motor_constants else np.asarray(r.drives.K_m, float),
            "J_a": np.asarray(r.drives.J_a, float) * rng.uniform(0.8, 1.2, 3),
            "tau_mu": f.improved_tau_mu * rng.uniform(0.5, 3, 3),
            "K_f": f.improved_K_f * rng.uniform(0.5, 3, 3),
            "K_f2": f.improved_K_f2 * rng.uniform(0.5, 3, 3),
            "improved": improved}


def robot_figures(robot, description: str = "") -> dict:
    """A robot's own figures in :func:`drawn_truth`'s form (its active
    friction model), to write it as a truth file."""
    r = load_robot(robot) if isinstance(robot, str) else robot
    tau_mu, K_f, K_f2 = r.friction.active()
    return {"description": description or f"the figures of robot {r.name}",
            "mass": r.links.mass, "com": r.links.com, "inertia": r.links.inertia,
            "K_m": r.drives.K_m, "J_a": r.drives.J_a, "tau_mu": tau_mu, "K_f": K_f,
            "K_f2": K_f2, "improved": bool(r.friction.use_improved)}


def _arr(v) -> str:
    v = np.asarray(v, float)
    if v.ndim == 2:
        return "[" + ", ".join(_arr(row) for row in v) + "]"
    return "[" + ", ".join(f"{float(x):.10g}" for x in v) + "]"


def truth_text(t: dict, base: str = "v15") -> str:
    """The truth file of a drawn truth. The base friction model takes the
    drawn figures as its own (tau_mu, K_f; K_f2 too), the improved one as
    improved_*."""
    description = t.get("description") or f"drawn truth, seed {t['seed']}"
    fr = (["use_improved = true", f"improved_tau_mu = {_arr(t['tau_mu'])}",
           f"improved_K_f = {_arr(t['K_f'])}", f"improved_K_f2 = {_arr(t['K_f2'])}"]
          if t["improved"] else
          ["use_improved = false", f"tau_mu = {_arr(t['tau_mu'])}", f"K_f = {_arr(t['K_f'])}",
           f"K_f2 = {_arr(t['K_f2'])}"])
    return "\n".join([
        f'base = "{base}"', f'description = "{description}"', "",
        "[links]", f"mass = {_arr(t['mass'])}", f"com = {_arr(t['com'])}",
        f"inertia = {_arr(t['inertia'])}", "",
        "[drives]", f"K_m = {_arr(t['K_m'])}", f"J_a = {_arr(t['J_a'])}", "",
        "[friction]", *fr, ""])
