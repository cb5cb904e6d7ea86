"""``python -m orchestration`` and the ``adcosim`` command: the CLI (:func:`orchestration.cli.main`),
with a Ctrl-C during its start-up (its imports, before its own handlers are installed) reported
in one line, exit 130, instead of a traceback; the process then leaves without the interpreter's
teardown (:func:`_leave`)."""

import os
import sys
import threading


def main(argv=None) -> int:
    """Entry point of the ``adcosim`` command; returns the exit code (called with ``argv``, as a
    function; without, as the process's command, it ends the process: :func:`_leave`)."""
    try:
        from .cli import main as cli_main

        code = cli_main(argv)
    except KeyboardInterrupt:
        print("adcosim: interrupted", file=sys.stderr)
        code = 130
    if argv is None:
        _leave(code)
    return code


def _leave(code: int) -> None:
    """End the process with ``code`` once what its exit does that anyone sees is done: the
    ``atexit`` handlers (the FMU instances freed, temporary folders removed, worker pools and
    their queues closed, log handlers flushed) and stdout and stderr flushed. The interpreter's
    teardown of every module and object is skipped: it changes nothing outside the process and
    took 30 ms of every command (1.6 % of a 400-case Monte Carlo). Returns (a normal exit) while
    another thread that exit would wait for still runs."""
    import atexit

    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.current_thread()):
        return
    run_exit_functions = getattr(atexit, "_run_exitfuncs", None)
    if run_exit_functions is None:  # pragma: no cover - not CPython: the interpreter's own exit
        return
    run_exit_functions()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (`adcosim ... | head`): nothing more to say
            pass
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
