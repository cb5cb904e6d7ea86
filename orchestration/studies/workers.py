"""The worker processes of every study, and the only place that reaches a pool's processes.

Local pools (:func:`worker_pool`) are :class:`concurrent.futures.ProcessPoolExecutor` objects
started in a safe context (:func:`_context`). Their workers leave SIGINT to the adcosim
process and die with it, however it dies (:func:`_die_with_parent`). SIGTERM either ends a
worker at once (the cases of a study: a lost case is rerun on resume) or, for the figure
pool of ``adcosim reproduce`` (``unwind=True``), lets the job running unwind first, so an
atomic write removes its temporary file (:func:`run_job`). :func:`terminate` stops a pool's
workers now. A Dask cluster is reached through :func:`connect` (TLS, the exposure warning)
and :func:`client_for`.
"""

from __future__ import annotations

import multiprocessing
import os
import re
import signal
import sys
import threading
import time

from ..errors import ScenarioError
from . import signals

__all__ = ["default_workers", "worker_pool", "keep_freed_memory", "run_job", "terminate", "connect", "client_for",
           "use_tls_files", "scheduler_exposure", "checked_workers"]


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _pythonfmu_loaded() -> bool:
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            return any("/binaries/linux64/" in line for line in maps)
    except OSError:  # pragma: no cover - not Linux
        return True


def _context():
    """``fork`` while no FMU library is loaded and no other thread runs, else ``forkserver``.

    A forked child would inherit a loaded pythonfmu runtime's process-wide state, or a lock
    another thread holds (e.g. a Dask client's event loop). The fork
    server is a clean interpreter started once per process (it imports this module and
    never loads an FMU), so later pools fork from it cheaply; ``spawn`` where neither exists.
    """
    methods = multiprocessing.get_all_start_methods()
    others = [t for t in threading.enumerate() if t is not threading.current_thread()
              and t.name != signals.WATCHDOG_THREAD]  # the watchdog only waits on a pipe: no lock to inherit
    if "fork" in methods and not others and not _pythonfmu_loaded():
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["orchestration.studies.parallel"])
        return context
    return multiprocessing.get_context("spawn")


def worker_pool(workers: int, *, unwind: bool = False, setup=None):
    """A pool of ``workers`` local worker processes whose workers leave SIGINT to adcosim and
    die with it (:func:`_worker_start`): every local pool of adcosim is made here.

    Parameters
    ----------
    workers : int
        The number of worker processes.
    unwind : bool
        SIGTERM lets a job started with :func:`run_job` unwind before the worker exits (its
        ``finally`` clauses run: temporary files are removed); else SIGTERM ends the worker at once.
    setup : callable, optional
        Called with no arguments in each worker once its signals are set (a module-level
        function: it is pickled for the workers).
    """
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, mp_context=_context(), initializer=_worker_start,
                               initargs=(os.getpid(), unwind, setup))


def _worker_start(parent: int, unwind: bool = False, setup=None) -> None:
    """The initializer of a local pool's worker: its signals (:func:`_worker_signals`), its
    life bound to the adcosim process ``parent`` (:func:`_die_with_parent`), then ``setup``."""
    _worker_signals(unwind)
    _die_with_parent(parent)
    if setup is not None:
        setup()


KEPT_HEAP = 64 << 20
"""Freed memory a process running a study's cases keeps for its next case [bytes]
(:func:`keep_freed_memory`, called as its :class:`orchestration.studies.parallel.SlavePool` is made)."""


def keep_freed_memory() -> None:
    """Keep the memory of one case's arrays for the next case (glibc: ``mallopt``; nothing
    elsewhere).

    A case allocates and frees arrays of about a megabyte (the columns its metrics read, the
    screen of the recording buffer). glibc hands such blocks back to the kernel when they are
    freed (its mmap threshold, then its trim threshold, adapt to them), so every case faulted
    the same pages in again: 160 000 page faults and 0.3 s of system time in a 400-case Monte
    Carlo of ``paper``. Fixed thresholds of :data:`KEPT_HEAP` (the mmap threshold at glibc's
    largest, 32 MiB) keep them in the heap: 24 000 page faults, as many as the start-up's.
    """
    if not os.uname().sysname == "Linux":
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.mallopt(-1, KEPT_HEAP)        # M_TRIM_THRESHOLD: free memory at the heap's top kept
        libc.mallopt(-3, min(KEPT_HEAP, 32 << 20))  # M_MMAP_THRESHOLD: smaller blocks come from the heap
    except (OSError, AttributeError):  # pragma: no cover - not glibc: its own allocator's policy
        pass


PARENT_POLL_S = 0.5
"""How often a local worker checks that the adcosim process that started it still runs [s]."""


def _die_with_parent(parent: int) -> None:
    """End this worker process when the adcosim process ``parent`` dies, however it dies
    (SIGKILL included), within :data:`PARENT_POLL_S`: on Linux the kernel sends SIGKILL at the
    death of the worker's parent process (``PR_SET_PDEATHSIG``, set through ``prctl``; the
    parent of a worker of the fork server is that server, which ends with adcosim), and a
    thread of the worker checks that ``parent`` runs and that the worker was not handed to
    another parent (which also covers a death before the signal was set, and other systems)."""
    _set_parent_death_signal()
    first = os.getppid()

    def gone() -> bool:
        if os.getppid() != first:
            return True
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            pass
        return False

    def watch() -> None:
        while not gone():
            time.sleep(PARENT_POLL_S)
        os._exit(1)  # nothing of a case is worth keeping: its row is the parent's, gone with it

    if gone():
        os._exit(1)
    threading.Thread(target=watch, name="adcosim-parent-watch", daemon=True).start()


def _set_parent_death_signal() -> None:
    """``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux (ctypes); nothing elsewhere."""
    if not os.uname().sysname == "Linux":
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl: the watching thread alone
        pass


def _worker_signals(unwind: bool = False) -> None:
    """A worker process leaves SIGINT to the adcosim process (which stops the study and
    terminates the workers) and dies on SIGTERM, at once or, with ``unwind``, once its job has
    unwound (:func:`_unwind_on_sigterm`): it must not inherit the parent's handlers, which only
    set a flag."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _unwind_on_sigterm if unwind else signal.SIG_DFL)


class Stopped(BaseException):
    """Raised in a worker of an ``unwind`` pool by SIGTERM: the job ends through its ``finally``
    and ``except`` clauses (an atomic write removes its temporary file)."""


_job_state = {"in_job": False, "stop": False}


def _unwind_on_sigterm(signum, frame) -> None:
    _job_state["stop"] = True
    if not _job_state["in_job"]:  # idle: nothing to clean up
        os._exit(128 + signum)
    # The exception may land anywhere, e.g. in a callback that Python reports as "ignored": the
    # stopped worker says nothing more (the adcosim process reports the interrupt or the error).
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    raise Stopped


def run_job(fn, args, kwargs):
    """Run a job in a worker of an ``unwind`` pool (``pool.submit(run_job, fn, args, kwargs)``).
    After SIGTERM the worker exits as soon as the job has unwound, even if the job caught the
    exception on its way (e.g. inside an FMU), and runs no further job."""
    if _job_state["stop"]:
        os._exit(128 + signal.SIGTERM)
    _job_state["in_job"] = True
    try:
        return fn(*args, **kwargs)
    finally:
        _job_state["in_job"] = False
        if _job_state["stop"]:
            os._exit(128 + signal.SIGTERM)


def terminate(executor, *, grace: float = 5.0, kill: bool = False, cancel: bool = False) -> None:
    """Stop the pool's workers now (SIGTERM; their running jobs are lost) and wait up to
    ``grace`` seconds for each; with ``kill``, SIGKILL the ones still alive then (a job blocked
    in C does not see SIGTERM soon). ``cancel``: first cancel the jobs not started (the pool's
    own way: never ``future.cancel()``, after which Python 3.11's pool fails to mark a cancelled
    future broken when its workers stop, and hangs)."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    if cancel:
        executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=grace)
        if kill and process.is_alive():
            process.kill()
            process.join()


# -- a cluster only for its owner -------------------------------------------------------

TLS_KEYS = {"ca": "distributed.comm.tls.ca-file", "cert": "distributed.comm.tls.client.cert",
            "key": "distributed.comm.tls.client.key"}
"""The Dask configuration keys the ``--tls-*`` options set (what a Dask configuration file or
``DASK_DISTRIBUTED__COMM__TLS__...`` variables set otherwise)."""


def use_tls_files(ca: str | None = None, cert: str | None = None, key: str | None = None) -> None:
    """Set Dask's TLS settings for this process's client (:data:`TLS_KEYS`): the CA that signed
    the scheduler's certificate, and this client's certificate and key; None keeps Dask's own
    (and Dask, an optional extra, is not imported)."""
    settings = {TLS_KEYS[name]: str(value) for name, value in (("ca", ca), ("cert", cert), ("key", key)) if value}
    if settings:
        import dask

        dask.config.set(settings)


def _loopback(host: str) -> bool:
    """True for a loopback host (``localhost``, ``127.0.0.0/8``, ``::1``); a name is not looked up."""
    import ipaddress

    host = host.strip("[]")
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def scheduler_exposure(address: str) -> str | None:
    """The warning for a scheduler reached in plain TCP on an address other than loopback (what
    it exposes), None for a ``tls://`` or loopback one. Only the address is looked at: nothing
    is sent anywhere."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if scheme != "tcp":
        return None
    host = rest.rpartition(":")[0] or rest
    if _loopback(host):
        return None
    return (f"--scheduler {address} is plain TCP on a network address: anyone who can reach it can submit "
            "work that runs as the workers' user (Dask runs the pickles it receives) and read the cases; use "
            "tls:// with certificates (--tls-ca-file, --tls-cert, --tls-key)")


_clients: dict = {}
"""Scheduler address -> the client :func:`connect` made ahead (``keep``), for the study's run."""


def connect(scheduler: str, keep: bool = True):
    """A Dask client of ``scheduler`` with Dask's security settings (:func:`use_tls_files` or
    Dask's configuration; encryption required for ``tls://``), within Dask's
    ``distributed.comm.timeouts.connect`` when set (``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT``),
    else 20 s; first, the one-line warning of :func:`scheduler_exposure`. With ``keep`` (a
    command's check before it writes anything), the client is kept for :func:`execute`.

    Raises
    ------
    ScenarioError
        The scheduler cannot be reached, or the TLS handshake fails (a certificate the other
        side does not accept, a file that is not one): one line.
    """
    if scheduler in _clients:
        return _clients[scheduler]
    warning = scheduler_exposure(scheduler)
    if warning:
        sys.stderr.write(f"adcosim: warning: {warning}\n")
    tls = scheduler.startswith("tls://")
    try:
        import dask
        from distributed import Client
        from distributed.security import Security

        timeout = dask.config.get("distributed.comm.timeouts.connect") \
            if os.environ.get("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT") else "20s"
        security = Security(require_encryption=True) if tls else Security()
        client = Client(scheduler, timeout=timeout, security=security)
    except ImportError:
        raise ScenarioError("--scheduler", scheduler,
                            "needs Dask distributed: pip install 'adcosim[cluster]'") from None
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        text = " ".join(str(exc).split())[:300] or type(exc).__name__
        if tls:
            raise ScenarioError("--scheduler", scheduler, f"no TLS connection to the scheduler ({text}); check the "
                                "certificates (--tls-ca-file, --tls-cert, --tls-key, or Dask's distributed.comm.tls "
                                "settings)") from None
        raise ScenarioError("--scheduler", scheduler, f"cannot reach the scheduler: {text}") from None
    if keep:
        _clients[scheduler] = client
    return client


def client_for(scheduler: str):
    """The client :func:`connect` kept for ``scheduler`` (handed over: the caller closes it),
    else a new one."""
    return _clients.pop(scheduler, None) or connect(scheduler, keep=False)


_SCHEDULER = re.compile(r"^([a-z][a-z0-9+]*://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")


def checked_workers(workers: int | None, scheduler: str | None = None, tls: dict | None = None) -> int:
    """``--workers`` (default: one per core), checked with ``--scheduler`` and the TLS files
    (``tls``: ``{"ca-file", "cert", "key"}`` -> a path or None) before anything runs; the
    scheduler is reached (and its certificates accepted) now."""
    if scheduler is not None and not _SCHEDULER.match(scheduler):
        raise ScenarioError("--scheduler", scheduler, "is not a scheduler address (e.g. tcp://host:8786)")
    if workers is not None and workers < 1:
        raise ScenarioError("--workers", str(workers), "must be >= 1")
    _cluster_tls(tls or {}, scheduler)
    return default_workers() if workers is None else workers


def _cluster_tls(files: dict, scheduler: str | None) -> None:
    """``--tls-ca-file``, ``--tls-cert``, ``--tls-key``: readable files, only with a ``tls://``
    scheduler; set as Dask's TLS settings for the client (:func:`use_tls_files`)."""
    for name, value in files.items():
        if value is None:
            continue
        if not (scheduler or "").startswith("tls://"):
            raise ScenarioError(f"--tls-{name}", value, "needs --scheduler tls://HOST:PORT")
        if not os.path.isfile(value) or not os.access(value, os.R_OK):
            raise ScenarioError(f"--tls-{name}", value, "is not a readable file (a PEM certificate or key)")
    use_tls_files(files.get("ca-file"), files.get("cert"), files.get("key"))
    if scheduler is not None:
        connect(scheduler)
