"""Damping adaptation of the impedance model (impedance.md): when the sensed
force passes a threshold (contact), raise the damping b to ``b_raise`` and
let it fall linearly in time, over ``decay_s``, to ``b_hold``, a value suited
to holding contact. With a world model (the surface height known within
``approach_distance``) the raise comes before impact: while the tool point
is within ``approach_distance`` above the known surface and not yet in
contact, b = ``b_raise``, so the arm arrives slowly; the decay starts at
contact.

States: ``free`` (the model's own b), ``approach`` (world model: b_raise),
``contact`` (b_raise -> b_hold, linearly, then b_hold). Contact ends when the
force has stayed below ``release_N`` for ``release_s``; a new crossing of
the threshold after the force fell below ``release_N`` (a bounce) restarts
the ramp. The adapted b applies to all three axes.

>>> a = DampingAdaptation(AdaptationParameters(decay_s=1.0, b_hold=1000.0))
>>> a.damping(0.0, 0.0, 1.0), a.damping(0.01, 12.0, 1.0), a.damping(0.51, 12.0, 1.0)
(None, 3000.0, 2000.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from v15base.errors import UserError

__all__ = ["AdaptationParameters", "DampingAdaptation"]


@dataclass(frozen=True)
class AdaptationParameters:
    """Damping adaptation settings (forces in N, damping in kg/s, times in s,
    heights in m, base frame). ``surface_height`` None: no world model."""

    threshold_N: float = 10.0
    b_raise: float = 3000.0
    b_hold: float = 1000.0
    decay_s: float = 1.0
    release_N: float = 5.0
    release_s: float = 0.5
    surface_height: float | None = None
    approach_distance: float = 0.02

    RANGES = {
        "threshold_N": (0.1, 1000.0), "b_raise": (0.0, 1e5), "b_hold": (0.0, 1e5),
        "decay_s": (0.0, 100.0), "release_N": (0.0, 1000.0), "release_s": (0.0, 100.0),
        "surface_height": (-10.0, 10.0), "approach_distance": (0.0, 1.0),
    }

    def validated(self) -> "AdaptationParameters":
        """A checked copy; a UserError names the first bad value."""
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "surface_height" and v is None:
                continue
            lo, hi = self.RANGES[f.name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not lo <= v <= hi:
                raise UserError(f"adaptation {f.name} = {v!r}: must be a number in "
                                f"[{lo:g}, {hi:g}]")
        if self.release_N > self.threshold_N:
            raise UserError(f"adaptation release_N = {self.release_N:g} N is above "
                            f"threshold_N = {self.threshold_N:g} N")
        return replace(self, **{f.name: (None if getattr(self, f.name) is None
                                         else float(getattr(self, f.name))) for f in fields(self)})


class DampingAdaptation:
    """The adaptation state machine (see the module text)."""

    def __init__(self, parameters: AdaptationParameters | None = None) -> None:
        self.parameters = (parameters or AdaptationParameters()).validated()
        self.reset()

    def reset(self) -> None:
        self.state = "free"
        self._t_contact = 0.0
        self._t_below: float | None = None
        self._dropped = False      # the force fell below release_N since the last raise
        self.raises = 0            # times b was raised (contacts and bounces)

    def set_parameters(self, parameters: AdaptationParameters) -> None:
        """New settings; the state is kept."""
        self.parameters = parameters.validated()

    def _in_zone(self, height: float, margin: float = 0.0) -> bool:
        p = self.parameters
        return p.surface_height is not None and height <= p.surface_height + p.approach_distance \
            + margin

    def damping(self, t: float, force: float, height: float) -> float | None:
        """b for this period (None: the model's own b).

        :param t: time (s); :param force: magnitude of the sensed force (N);
        :param height: tool point height (m, base frame), for the world model.
        """
        p = self.parameters
        if self.state != "contact":
            if force >= p.threshold_N:
                self._raise(t)
            elif self._in_zone(height):
                self.state = "approach"
            elif self.state == "approach" and not self._in_zone(height, p.approach_distance):
                self.state = "free"      # left the zone (with a margin against chatter)
        else:
            if force < p.release_N:
                self._dropped = True
                if self._t_below is None:
                    self._t_below = t
                if t - self._t_below >= p.release_s - 1e-12:
                    self.state = "approach" if self._in_zone(height) else "free"
            else:
                self._t_below = None
                if force >= p.threshold_N and self._dropped:
                    self._raise(t)       # a bounce: contact again
        if self.state == "free":
            return None
        if self.state == "approach":
            return p.b_raise
        if p.decay_s <= 0.0:
            return p.b_hold
        r = min(1.0, max(0.0, (t - self._t_contact) / p.decay_s))
        return p.b_raise + (p.b_hold - p.b_raise) * r

    def _raise(self, t: float) -> None:
        self.state = "contact"
        self._t_contact = t
        self._t_below = None
        self._dropped = False
        self.raises += 1
