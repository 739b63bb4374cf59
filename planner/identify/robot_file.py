"""The identified robot as a robot file: a TOML document holding one robot
table at its top level in robots.toml's format, ``base = "v15"`` and the
identified keys: ``[links]`` mass, com and inertia of every link, ``[drives]``
J_a, ``[friction]`` the base model's three keys (the base robot's
``use_improved = false`` selecting them). The base parameters the fit
estimated go in as comments. Every component reads it as it
reads a robot of robots.toml: ``--robot FILE``, ``robot = "FILE"`` in a
problem file, ``--truth FILE``.

Standard errors and 95 % intervals go in as comments. An estimate below
zero (a friction figure the data cannot tell from zero) is written as 0,
the plant's lower bound.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np

from planner.identify.fit import Z95
from v15base.errors import UserError

__all__ = ["robot_toml", "write_robot_file"]


def _arr(v) -> str:
    return "[" + ", ".join(f"{float(x):.8g}" for x in np.asarray(v, float).reshape(-1)) + "]"


def _rows(rows) -> str:
    return "[" + ", ".join(_arr(r) for r in rows) + "]"


def robot_toml(fit, base: str = "v15", description: str = "", verdict: str = "") -> str:
    """The robot file's text for a :class:`planner.identify.fit.FitResult`;
    ``verdict``: the held-out run's one line (planner/identify/holdout.py),
    written as a comment (and into the description when the fit does not
    hold, so that whatever prints the robot's description says so)."""
    p = written_parameters(fit)
    se = fit.stderr
    bad = verdict.startswith(("FIT DOES NOT", "fit not validated"))
    lines = [
        "# Robot identified by `v15 identify` from the currents and motion the",
        "# controller measured (docs/identification.md): the physically consistent",
        "# parameters nearest the estimated base parameters (listed at the end with",
        "# their standard errors; what the currents cannot tell is the base robot's).",
        *([f"# {verdict}"] if verdict else []),
        f'base = "{base}"',
        f'description = "{description or "identified robot"}'
        f'{" - THE FIT DOES NOT HOLD (held-out run)" if bad else ""}"',
        "",
        "[links]",
        f"# link 3: mass {p['mass_3']:.4g} +- {se['mass_3']:.2g} kg "
        f"(95 %: {p['mass_3'] - Z95 * se['mass_3']:.4g} .. {p['mass_3'] + Z95 * se['mass_3']:.4g},"
        " links 1 and 2 taken as the base robot's where the currents cannot tell them)",
        f"mass = {_arr(p['mass'])}",
        f"com = {_rows(p['com'])}",
        f"inertia = {_rows(p['inertia'])}",
        "",
        "[drives]",
        f"J_a = {_arr(p['J_a'])}",
        "",
        "[friction]",
    ]
    for key in ("tau_mu", "K_f", "K_f2"):
        v, s_ = np.asarray(p[key]), np.asarray(se[key])
        lines.append("# +- " + ", ".join(f"{x:.2g}" for x in s_) + "; 95 %: "
                     + ", ".join(f"{a:.4g} .. {c:.4g}" for a, c in zip(v - Z95 * s_, v + Z95 * s_)))
        lines.append(f"{key} = {_arr(v)}")
    lines += ["", f"# base parameters (condition number of the excitations: "
                  f"{fit.condition_number:.3g}), estimate +- standard error:"]
    lines += [f"#   {b['name']} = {b['value']:.6g} +- {b['stderr']:.2g}"
              for b in fit.base_parameters()]
    return "\n".join(lines) + "\n"


def written_parameters(fit) -> dict:
    """The estimates as written (friction figures below zero as 0)."""
    p = fit.parameters()
    for key in ("tau_mu", "K_f", "K_f2"):
        p[key] = [max(0.0, float(x)) for x in p[key]]
    return p


def write_robot_file(fit, path, base: str = "v15", description: str = "",
                     verdict: str = "") -> Path:
    """Write the robot file (its folder is created); UserError if it cannot."""
    path = Path(path)
    text = robot_toml(fit, base, description or
                      f"identified {datetime.datetime.now().strftime('%Y-%m-%d %H:%M')} from "
                      f"{len(fit.names)} runs ({', '.join(fit.names)})", verdict)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot write the robot file ({exc.strerror})") from None
    return path
