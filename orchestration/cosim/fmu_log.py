"""Where the FMUs' log messages go during a command: the ``--fmu-log`` file (tab-separated, one
line per message) and, with ``--verbose``, stderr (:func:`fmu_log_sinks`, over
:func:`orchestration.cosim.fmi.set_log_sink`)."""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

from ..errors import ScenarioError
from ..outputs import folder
from . import fmi

__all__ = ["FmuLogSink", "fmu_log_sinks"]


class FmuLogSink:
    """Receives every FMU log message (see :func:`orchestration.cosim.fmi.set_log_sink`): writes it to
    the ``--fmu-log`` file and, with ``--verbose``, to stderr.

    The file is opened at the first message (a refused command writes none) and claimed as
    adcosim's in its folder's record (:func:`orchestration.outputs.folder.claim`): it replaces
    only a log adcosim wrote, or any file under ``--force``.
    """

    HEADER = "time\tinstance\tstatus\tcategory\tmessage\n"

    def __init__(self, path=None, echo=None):
        self.path, self.echo = path, echo
        self.stream = None

    def _file(self):
        if self.stream is None and self.path:
            folder.claim(self.path)
            try:
                self.stream = os.fdopen(folder.open_file(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666), "w",
                                        encoding="utf-8")
            except OSError as exc:
                raise ScenarioError("--fmu-log", str(self.path), f"cannot be written: {exc.strerror}") from None
            self.stream.write(self.HEADER)
        return self.stream

    def __call__(self, time, instance, status, category, message) -> None:
        when = "" if time is None else repr(time)
        flat = " ".join(message.split())
        stream = self._file()
        if stream is not None:
            stream.write(f"{when}\t{instance}\t{status}\t{category}\t{flat}\n")
            stream.flush()
        if self.echo is not None:
            self.echo.write(f"FMU {instance} t={when or '-'} {status} [{category}]: {flat}\n")

    def close(self, ran: bool) -> None:
        """Close the file; a command that ran (``ran``) with no message still leaves the header."""
        if ran:
            self._file()
        if self.stream is not None:
            self.stream.close()
            self.stream = None
            folder.record(self.path)


@contextlib.contextmanager
def fmu_log_sinks(path=None, verbose: bool = False):
    """The FMU log sink of ``--fmu-log`` (``path``) and ``--verbose`` (stderr) for a command;
    ``path`` is checked first (a folder, or a file adcosim did not write without ``--force``: refused)."""
    if not path and not verbose:
        yield
        return
    if path:
        target = Path(path)
        if target.is_dir() or not target.parent.is_dir():
            raise ScenarioError("--fmu-log", str(path), "cannot be written (give a file in an existing folder)")
        folder.check_names(target.parent, [target.name], "--fmu-log")
    sink = FmuLogSink(path or None, sys.stderr if verbose else None)
    previous = fmi.set_log_sink(sink)
    ran = False
    try:
        yield
        ran = True
    finally:
        fmi.set_log_sink(previous)
        sink.close(ran)
