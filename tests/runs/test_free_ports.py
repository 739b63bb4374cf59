"""Runs started side by side (``v15 faults --jobs``, a report's executions)
choose their ports free, but take them only as their processes listen: a
start-up that loses a port is tried again on other free ports
(``station.run.start_on_free_ports``; the Run is a stand-in here - the
fault catalogue and the reports start real ones through it)."""

from __future__ import annotations

import pytest

import station.run as run_module
from runtime.run_config import Ports, RunConfig
from station.run import StartupFailed, start_on_free_ports


class _Run:
    """Records how it was made; its start fails while ``failures`` last."""

    made: list = []
    failures = 0

    def __init__(self, config, record, overwrite=False, **options) -> None:
        self.config, self.record, self.overwrite = config, record, overwrite
        self.closed = False
        _Run.made.append(self)

    def start(self):
        if _Run.failures:
            _Run.failures -= 1
            raise StartupFailed("process(es) exited during start-up: hardware (exit code 1)")
        return self

    def close(self) -> None:
        self.closed = True


@pytest.fixture
def fake_run(monkeypatch):
    _Run.made = []
    monkeypatch.setattr(run_module, "Run", _Run)
    return _Run


CFG = RunConfig(ports=Ports.from_base(20000), mode="lockstep", duration_s=0.2)


def test_a_start_up_that_fails_starts_again_on_other_free_ports(fake_run, tmp_path):
    fake_run.failures = 1
    run = start_on_free_ports(CFG, tmp_path / "run.mcap")
    first, second = fake_run.made
    assert run is second and first.closed and not second.closed
    assert first.config.ports != second.config.ports != CFG.ports      # chosen free each time
    assert first.config.replace(ports=CFG.ports) == CFG                 # nothing else changed
    assert not first.overwrite and second.overwrite     # the failed attempt's file is replaced


def test_the_last_attempt_says_why(fake_run, tmp_path):
    fake_run.failures = 2
    with pytest.raises(StartupFailed, match=r"hardware \(exit code 1\)"):
        start_on_free_ports(CFG, tmp_path / "run.mcap", attempts=2)
    assert len(fake_run.made) == 2 and all(r.closed for r in fake_run.made)
