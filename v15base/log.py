"""Logging of every process of the project, set up in one place.

Loggers are named after the process and component that writes: ``v15`` (the
command line), ``v15.hardware``, ``v15.cpu0``, ``v15.cpu0.rti600``,
``v15.cpu1``, ``v15.cpu2``, ``v15.station``, ``v15.runtime``,
``v15.planner``... (:func:`logger`).

- stderr shows the records at ``--log-level`` and above (default WARNING) as
  ``v15 COMPONENT: message``, the lines the processes have always printed
  (``v15 hardware: safe stop not published (...)``); a record logged with
  ``extra=SHOWN`` (a process's summary: the hardware's final state, a
  command's one-line error) is shown at any level, as a print would be;
- a run's log file (:func:`log_file`, ``v15 run`` writes
  ``<recording>.log``) gets every record at INFO and above (or the level
  given, if lower) of every process, with the time, process and logger:
  ``2026-12-17 06:50:32.123 hardware[4242] v15.hardware INFO: final state ...``;
- child processes (spawned, not forked) inherit the level and the log file
  through the environment (``V15_LOG_LEVEL``, ``V15_LOG_FILE``) and call
  :func:`configure` with their own process name first thing.

>>> logger("cpu0.rti600").name
'v15.cpu0.rti600'
>>> level_number("info")
20
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from pathlib import Path

from v15base.errors import UserError

__all__ = ["LEVELS", "SHOWN", "configure", "level_number", "log_file", "logger"]

LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")
DEFAULT_LEVEL = "WARNING"
LEVEL_ENV = "V15_LOG_LEVEL"
FILE_ENV = "V15_LOG_FILE"
SHOWN = {"shown": True}     # extra= of a record shown on stderr at any level
FILE_FORMAT = "%(asctime)s.%(msecs)03d %(v15_process)s[%(process)d] %(name)s %(levelname)s: %(message)s"
DATE_FORMAT = "%Y-%m-%d %H:%M:%S"

_state = {"process": "v15", "level": logging.WARNING}
_handlers: dict[str, logging.Handler] = {}


def logger(component: str = "") -> logging.Logger:
    """The logger of ``component`` (``"hardware"``, ``"cpu0.rti600"``): ``v15.COMPONENT``."""
    return logging.getLogger(f"v15.{component}" if component else "v15")


def level_number(name: str) -> int:
    """``"info"`` -> logging.INFO; a UserError for a name that is not a level."""
    text = str(name).strip().upper()
    if text not in LEVELS:
        raise UserError(f"log level {name!r}: not one of {', '.join(LEVELS)}")
    return logging.getLevelName(text)


class _Process(logging.Filter):
    """Stamps a record with the name of the run's process that wrote it."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.v15_process = _state["process"]
        return True


class _StderrFormatter(logging.Formatter):
    """``v15 COMPONENT: message`` for the project's loggers, ``NAME: message``
    for a library's."""

    def format(self, record: logging.LogRecord) -> str:
        name = record.name
        if name == "v15":
            prefix = "v15"
        elif name.startswith("v15."):
            prefix = f"v15 {name[4:]}"
        else:
            prefix = name
        text = f"{prefix}: {record.getMessage()}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        return text


class _Stderr(logging.Handler):
    """Writes to whatever ``sys.stderr`` is at the moment (a test's capture,
    a child's redirected stream), the ``--log-level`` records and the shown
    ones."""

    terminator = "\n"

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno < _state["level"] and not getattr(record, "shown", False):
            return
        try:
            stream = sys.stderr
            stream.write(self.format(record) + self.terminator)
            stream.flush()
        except RecursionError:
            raise
        except Exception:  # noqa: BLE001 - logging's own policy: report, never raise
            self.handleError(record)


def _v15_level() -> int:
    """The level of the project's loggers: the lowest any handler takes
    (shown records are INFO; the log file takes INFO)."""
    return min(_state["level"], logging.INFO)


def _install() -> None:
    """The stderr handler on the root logger (once, at import: a shown record
    is printed in any process, configured or not); the project's loggers
    pass INFO on (a library's keep the root's level)."""
    if "stderr" in _handlers:
        return
    h = _Stderr()
    h.setFormatter(_StderrFormatter())
    logging.getLogger().addHandler(h)
    _handlers["stderr"] = h
    logging.getLogger("v15").setLevel(_v15_level())


def configure(process: str | None = None, level: str | int | None = None) -> None:
    """Set up this process's logging (again: replaces the earlier set-up).

    ``process`` names the process in the log file (``hardware``, ``cpu2``;
    default ``v15``); ``level`` is the stderr level (a name or number; default
    ``V15_LOG_LEVEL``, else WARNING). A log file named by ``V15_LOG_FILE``
    (a run's, inherited from the process that started this one) is opened for
    appending."""
    if process is not None:
        _state["process"] = process
    if level is None:
        level = os.environ.get(LEVEL_ENV, DEFAULT_LEVEL)
    _state["level"] = level if isinstance(level, int) else level_number(level)
    _install()
    path = os.environ.get(FILE_ENV)
    if path and "file" not in _handlers:
        _open_file(Path(path), "a")
    logging.getLogger("v15").setLevel(_v15_level())
    if "file" in _handlers:
        _handlers["file"].setLevel(_v15_level())


class _LogFile(logging.FileHandler):
    """The run's log file; one it can no longer write (a full disk) says so
    once, in one line on stderr, and leaves the log to stderr: no traceback
    per record."""

    def handleError(self, record: logging.LogRecord | None) -> None:
        exc = sys.exc_info()[1]
        if _handlers.get("file") is self:
            _handlers.pop("file", None)
            logging.getLogger().removeHandler(self)
            why = getattr(exc, "strerror", None) or exc
            try:
                sys.stderr.write(f"v15: log file {self.baseFilename}: cannot be written "
                                 f"({why}); the log goes on on stderr only\n")
            except (OSError, ValueError):
                pass      # stderr is gone too: nothing left to tell

    def close(self) -> None:
        try:
            super().close()
        except OSError:
            self.handleError(None)      # the last flush of a full disk: said once, above


def _open_file(path: Path, mode: str) -> None:
    h = _LogFile(path, mode=mode, encoding="utf-8")
    h.setLevel(_v15_level())
    h.addFilter(_Process())
    h.setFormatter(logging.Formatter(FILE_FORMAT, DATE_FORMAT))
    logging.getLogger().addHandler(h)
    _handlers["file"] = h


def _close_file() -> None:
    h = _handlers.pop("file", None)
    if h is not None:
        logging.getLogger().removeHandler(h)
        h.close()


@contextlib.contextmanager
def log_file(path):
    """Within the block, every record of this process and of the child
    processes it starts goes to the file ``path`` too (created anew)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _close_file()
        path.write_bytes(b"")        # anew; then appended to by every process (O_APPEND)
        _open_file(path, "a")
    except OSError as exc:
        raise UserError(f"{path}: cannot write the run's log ({exc.strerror or exc})") from None
    before = os.environ.get(FILE_ENV)
    os.environ[FILE_ENV] = str(path.resolve())
    try:
        yield path
    finally:
        if before is None:
            os.environ.pop(FILE_ENV, None)
        else:
            os.environ[FILE_ENV] = before
        _close_file()


_install()
