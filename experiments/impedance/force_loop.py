"""CPU_0's force sensor LOOPREAD in a lockstep run: one reading per tick
through the register client, converted by :class:`controller.force_sensor.ForceChain`
and stored in a :class:`controller.force_sensor.ForceArea`.

In a lockstep run virtual time stands still between the reads of one tick,
so the 50 readings of BIAS are taken on 50 successive ticks (the original
averaged 50 readings taken one after another in time, too): while a bias is
being collected, the area keeps receiving unbiased samples.

``delay``: the area receives each reading that many ticks late - the
latency of the four-process run, where CPU_2 uses CPU_0's LOOPREAD sample
one controller period after it was read in lockstep (half a period in real
time); none by default (the reading just before the cycle).
"""

from __future__ import annotations

from collections import deque

from controller.force_sensor import (
    BIAS_SAMPLES,
    ForceArea,
    ForceChain,
    read_raw,
    start_conversion,
    stop_conversion,
)
from v15base.errors import UserError
from v15base.toml_fields import is_whole

__all__ = ["ForceLoop"]


class ForceLoop:
    """:param client: a RegisterClient to the force board.
    :param chain: calibration, bias and tools (default: the robot's).
    :param area: the shared area the samples go to (default: a new one).
    :param delay: ticks between a reading and its arrival in the area."""

    def __init__(self, client, chain: ForceChain | None = None, area: ForceArea | None = None,
                 robot="v15", delay: int = 0) -> None:
        if not is_whole(delay, 0, 100):
            raise UserError(f"force loop delay = {delay!r}: whole ticks in 0..100")
        self.delay = delay
        self._queue: deque = deque()
        self.client = client
        self.chain = chain or ForceChain.for_robot(robot)
        self.area = area or ForceArea()
        self.is_open = False
        self._bias_raws: list | None = None
        self._bias_n = 0

    def open(self) -> None:
        """OPEN: tools to identity, tool 0, zero bias, start conversion."""
        self.chain.reset()
        start_conversion(self.client)
        self.is_open = True

    def close(self) -> None:
        if self.is_open:
            self.is_open = False
            stop_conversion(self.client)

    def begin_bias(self, samples: int = BIAS_SAMPLES) -> None:
        """BIAS: average the next ``samples`` readings into the bias."""
        if not is_whole(samples, 1):
            raise UserError(f"BIAS samples = {samples!r}: a whole number >= 1")
        self._bias_raws, self._bias_n = [], samples

    @property
    def biasing(self) -> bool:
        return self._bias_raws is not None

    def tick(self, t_ms: int) -> None:
        """One LOOPREAD reading at virtual time t_ms."""
        if not self.is_open:
            raise UserError("force sensor is not open (OPEN first)")
        raw = read_raw(self.client)
        if self._bias_raws is not None:
            self._bias_raws.append(raw)
            if len(self._bias_raws) >= self._bias_n:
                self.chain.set_bias(self._bias_raws)
                self._bias_raws = None
        self._queue.append((t_ms, self.chain.wrench(raw)))
        if len(self._queue) > self.delay:
            self.area.put(*self._queue.popleft())
