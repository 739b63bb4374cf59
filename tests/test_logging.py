"""v15base/log.py: the stderr lines of the project's loggers, the level,
the records shown at any level, the log file of a block."""

from __future__ import annotations

import logging
import os

import pytest

from v15base import log
from v15base.errors import UserError


@pytest.fixture
def configured():
    yield
    log.configure("v15", "WARNING")


def test_stderr_shows_the_level_and_up_as_the_processes_lines(capsys, configured):
    log.configure("hardware", "WARNING")
    hw = log.logger("hardware")
    hw.info("an info line")
    hw.warning("safe stop not published (%s)", "gone")
    log.logger("cpu0.rti600").warning("loop sample lost")
    logging.getLogger("somelib").warning("a library's warning")
    assert capsys.readouterr().err.splitlines() == [
        "v15 hardware: safe stop not published (gone)",
        "v15 cpu0.rti600: loop sample lost",
        "somelib: a library's warning"]


def test_a_shown_record_is_printed_at_any_level(capsys, configured):
    log.configure("hardware", "CRITICAL")
    log.logger("hardware").info("final state at t = %d ms", 5, extra=log.SHOWN)
    log.logger("hardware").error("not shown")
    log.logger().error("error: %s", "bad", extra=log.SHOWN)
    assert capsys.readouterr().err == "v15 hardware: final state at t = 5 ms\nv15: error: bad\n"


def test_debug_shows_the_details(capsys, configured):
    log.configure(None, "debug")
    log.logger("runtime").debug("teardown: a token not undeclared")
    assert capsys.readouterr().err == "v15 runtime: teardown: a token not undeclared\n"


def test_a_log_file_takes_info_with_process_and_logger_and_is_closed_after(tmp_path, configured,
                                                                          capsys):
    log.configure("cpu2", "WARNING")
    path = tmp_path / "run.log"
    with log.log_file(path):
        assert os.environ[log.FILE_ENV] == str(path.resolve())   # the children's
        log.logger("cpu2").info("servo power on")
        log.logger("cpu2").debug("not in the file")
    log.logger("cpu2").warning("after the block")
    assert log.FILE_ENV not in os.environ
    lines = path.read_text().splitlines()
    assert len(lines) == 1 and lines[0].endswith(" cpu2[%d] v15.cpu2 INFO: servo power on"
                                                 % os.getpid())
    assert capsys.readouterr().err == "v15 cpu2: after the block\n"


def test_a_level_that_is_not_one_is_refused():
    with pytest.raises(UserError, match="log level 'loud': not one of DEBUG, INFO"):
        log.level_number("loud")
