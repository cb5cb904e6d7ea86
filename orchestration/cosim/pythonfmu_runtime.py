"""pythonfmu 0.7's runtime library: the workaround for its exit-time use after free.

pythonfmu FMUs carry a runtime library that embeds the Python interpreter; it cannot be
unloaded and resets its interpreter state from a library destructor after the C++ static
destructors freed it. :func:`release_pythonfmu_runtime` empties that state once the instances
of a library are freed (:class:`orchestration.cosim.fmi.FmuSlave` calls it in ``close``), and an
:mod:`atexit` hook (:func:`release_all_pythonfmu_runtimes`) does it for every pythonfmu library
mapped in the process, FMUs loaded by other hosts (libcosim) included. See
``docs/ARCHITECTURE.md`` ("pythonfmu 0.7 runtime").
"""

from __future__ import annotations

import atexit
import ctypes

__all__ = ["release_all_pythonfmu_runtimes", "release_pythonfmu_runtime"]


def release_pythonfmu_runtime(dll) -> bool:
    """Drop the process-wide Python state a pythonfmu runtime library keeps, if it is one.

    pythonfmu 0.7's runtime holds a global ``std::shared_ptr`` to its interpreter state and
    resets it from a library destructor (``finalizePythonInterpreter``). Its libraries cannot
    be unloaded (they carry unique C++ symbols), so that destructor runs only at process exit,
    after the C++ static destructors have already freed the state: a use after free that
    corrupts the heap at exit now and then ("corrupted double-linked list", seen under
    valgrind as an invalid read in ``finalizePythonInterpreter``). Calling the exported
    function ourselves once the instances of a library are freed leaves the pointer empty, so
    both exit paths do nothing. Instances still alive keep their own reference to the state,
    and a later ``fmi2Instantiate`` creates a new one, so this is safe at any time.

    Parameters
    ----------
    dll : ctypes.CDLL
        The FMU's library, still loaded (fmpy's ``FMU2Slave.freeInstance`` also unloads it:
        call this first). For adcosim's FMUs that is the loader, which forwards the call to
        the runtime it loaded (``<id>.pythonfmu.so`` beside it; nothing before an instance).

    Returns
    -------
    bool
        True if the library is a pythonfmu runtime and its state was released.
    """
    try:
        release = dll.finalizePythonInterpreter
    except (AttributeError, ValueError):  # not pythonfmu, or (garbled dlerror) not loaded
        return False
    release.argtypes = ()
    release.restype = None
    release()
    return True


def release_all_pythonfmu_runtimes() -> int:
    """:func:`release_pythonfmu_runtime` for every pythonfmu library mapped in this process.

    Covers FMUs loaded by other hosts in the same process (libcosim, plain fmpy), whose
    libraries we never see; an adcosim FMU maps two (the loader and its runtime), and the
    release is idempotent. Registered with :mod:`atexit`, so it runs before the C exit
    handlers that would otherwise touch the freed state. Linux only (reads
    ``/proc/self/maps``); elsewhere it does nothing.

    Returns
    -------
    int
        Number of pythonfmu libraries released.
    """
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            fields = [line.split(None, 5) for line in maps]
        paths = {f[5].strip() for f in fields if len(f) == 6}
    except OSError:
        return 0
    released = 0
    for path in sorted(p for p in paths if p.endswith(".so") and "/binaries/linux64/" in p):
        try:
            dll = ctypes.CDLL(path)  # the loaded copy: dlopen of the same file adds a reference
        except OSError:
            continue
        released += release_pythonfmu_runtime(dll)
    return released


atexit.register(release_all_pythonfmu_runtimes)
