"""The adcosim process's signals: SIGINT and SIGTERM stop a running master loop at its next
communication point (its stop flag), else interrupt the command; a watchdog thread reads the
signals while the main thread is inside an FMU call or the C step runner, and on a second
signal ends a run that hangs through the run's emergency stop (:data:`_finishing` fences it
from the run's writes). The workers' own signals are :mod:`orchestration.studies.workers`'."""

from __future__ import annotations

import signal
import threading
import time as _time

__all__ = ["install_signal_handlers", "restore_signal_handlers", "honour_interrupt", "received_signal",
           "WATCHDOG_THREAD"]


_state = {"signal": None, "flag": None, "emergency": None, "count": 0, "watchdog": None}


WATCHDOG_THREAD = "adcosim-signal-watchdog"


HUNG_WAIT_S = 0.5
"""After a second SIGINT/SIGTERM, how long the run may take to reach its next communication
point before it is ended where it hangs [s]."""


_finishing = threading.RLock()
"""The fence between the run and its emergency stop: held by every write of the run's rows
(:func:`_fenced`), by the run's end of stepping (:func:`orchestration.studies.runner._emergency`) and by the emergency stop
(to the process's exit). The two never write at once: once the emergency stop has it, the run
blocks at its next write, or at its end, until the process exits; once the run has ended its
stepping, no emergency stop starts."""


def _fenced(sink):
    """``sink(time, values)`` under :data:`_finishing`."""

    def write(time, values) -> None:
        with _finishing:
            sink(time, values)

    return write


def _watch(read_fd: int) -> None:
    """The watchdog thread: reads the signal numbers Python's C-level handler writes to the
    wakeup fd (even while the main thread is inside an FMU call that never returns, or in the C
    step runner, where no Python handler runs). Each SIGINT/SIGTERM while a run steps sets its
    stop flag at once, as the handler will (the C step runner reads it at its next point). On
    the second one, if the run has not ended its stepping within :data:`HUNG_WAIT_S`, the
    emergency stop of the run ends it (under :data:`_finishing`)."""
    import os

    while True:
        try:
            data = os.read(read_fd, 64)
        except InterruptedError:
            continue
        except OSError:
            return
        if not data:
            return
        for sig in data:
            if sig not in (signal.SIGINT, signal.SIGTERM) or _state["emergency"] is None:
                continue
            _stop_at_next_point(sig)
            _state["count"] += 1
            if _state["count"] < 2:
                continue
            end = _time.monotonic() + HUNG_WAIT_S
            while _state["emergency"] is not None and _time.monotonic() < end:
                _time.sleep(0.01)
            with _finishing:
                stop = _state["emergency"]
                if stop is not None:
                    stop(sig)  # does not return: os._exit


def _start_watchdog() -> None:
    """Route the signals' wakeup fd to the watchdog thread (main thread only, once)."""
    import os

    if _state["watchdog"] is not None or threading.current_thread() is not threading.main_thread():
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    try:
        signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    except ValueError:
        os.close(read_fd)
        os.close(write_fd)
        return
    thread = threading.Thread(target=_watch, args=(read_fd,), name=WATCHDOG_THREAD, daemon=True)
    thread.start()
    _state["watchdog"] = thread


def _stop_at_next_point(signum) -> bool:
    """Note ``signum`` and set the running loop's stop flag (it stops at its next communication
    point); False if no loop runs."""
    _state["signal"] = signum
    flag = _state["flag"]
    if flag is not None:
        flag[0] = True
    return flag is not None


def _handler(signum, frame) -> None:
    if not _stop_at_next_point(signum):
        raise KeyboardInterrupt


def install_signal_handlers() -> dict:
    """SIGINT and SIGTERM: stop a running master loop at its next point, else interrupt; a
    second one while an FMU call does not return ends the run where it is (the watchdog thread,
    :func:`_watch`, and the run's emergency stop, :func:`orchestration.studies.runner._emergency_stop`).

    Returns
    -------
    dict
        The previous handlers (for :func:`restore_signal_handlers`); empty when not called
        from the main thread (where Python allows no handler).
    """
    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _handler)
    except ValueError:  # not the main thread
        pass
    else:
        _start_watchdog()
    _state["signal"] = None
    return previous


def restore_signal_handlers(previous: dict) -> None:
    """Put back the handlers :func:`install_signal_handlers` replaced."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def honour_interrupt(previous: dict) -> int:
    """The exit code of an interrupted command (128 + the signal). From here to the process's
    end (worker pools shutting down, interpreter finalization) a further SIGINT or SIGTERM is
    ignored (``previous``: the handlers :func:`restore_signal_handlers` puts back): the interrupt
    is being honoured, and Python's finalization would otherwise leave the signal's default
    action (death by the signal, not this exit code)."""
    for sig in previous:
        previous[sig] = signal.SIG_IGN
    return 128 + (received_signal() or 2)


def received_signal() -> int | None:
    """The number of the last SIGINT/SIGTERM received (None if none)."""
    return _state["signal"]
