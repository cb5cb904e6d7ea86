"""The master loop's body for FMUs in C (``native/steps.c``): what runs between the FMI calls.

:meth:`orchestration.cosim.master.CoSimulation.advance` is the one master loop. When every slave
is an FMU (:class:`orchestration.cosim.fmi.FmuSlave`), it hands its steps to
:class:`NativeSteps`, which runs the same schedule through ``adcosim_steps`` in
``native/steps.c``: the FMUs' own ``fmi2GetReal``/``fmi2SetReal``/``fmi2DoStep``, called
through their C interface with the master's frame, the connections copied, each
connection's elements applied, rows recorded, in the order of the Python body
(``tests/test_native_steps.py`` checks both agree bit for bit on every scenario kind). What
goes is the Python between the calls: ctypes' argument handling, one closure per operation,
numpy's fancy indexing, and the calls of the elements whose maths has a C form
(:meth:`~orchestration.cosim.elements.ConnectionElement.native_form`: the linear dead-zone, a
gain, a saturation, a transport delay; their parameters are read from the element objects
when the plan is made, a delay's state is handed over around each run, :class:`_Delay`).
The other elements (expression branches, user classes) are called as the Python objects they
are, in their place in the chain; :attr:`NativeSteps.python_elements` names them.

Every non-OK status still goes to the slave's choke point (``FmuSlave._status``), every
exception (an element's, a status's, a sink's) leaves the loop as the same exception, and
the stop flag is read at each communication point.

The library is compiled once per source and Python ABI with the system C compiler
into ``<cache>-native/`` (beside the FMU extraction cache) and loaded as
:class:`ctypes.PyDLL` (called with the GIL held; the Python C-API functions it calls resolve
from the running interpreter). It releases the GIL while only C runs (the calls of FMUs that
are not pythonfmu ones, C elements, recording) and takes it again before anything that needs
Python: a loop of standalone FMUs switches it only at the buffer's flush and the progress
points, and a C FMU's call that never returns leaves the signal watchdog free to end the run.
No compiler, or ``ADCOSIM_NATIVE_STEPS=0``: the Python body runs.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import sys
import sysconfig
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np

from .extraction import cache_dir

__all__ = ["NativeSteps", "library", "unavailable_reason"]

SOURCE = Path(__file__).resolve().parent / "native" / "steps.c"
LINE = Path(__file__).resolve().parent.parent / "standalone" / "c" / "adcosim_line.h"
"""The one delay line of adcosim's C, which ``steps.c`` includes (shared with the standalone FMU)."""
READ, WRITE, COPY, CHAIN = 0, 1, 2, 3
TAU_CHUNK = 65536
"""Steps per call of ``adcosim_steps`` when a delay's ``tau(t)`` is tabulated (its table's length)."""
ELEMENT_KINDS = {"deadzone": 1, "gain": 2, "saturation": 3, "delay": 4}
"""The element kinds ``steps.c`` evaluates (``native_form()[0]`` -> its enum); 0 is a Python call."""
DONE, STOPPED = 0, 1


class _Element(Structure):
    _fields_ = [("kind", c_int), ("p", c_double * 4), ("object", c_void_p), ("ring", c_void_p),
                ("capacity", c_long), ("first", c_long), ("last", c_long), ("has_phi", c_int),
                ("phi", c_double), ("tau", c_void_p), ("tau_k0", c_long), ("tau_n", c_long)]


class _Delay:
    """A delay element run by ``steps.c``: its state handed between the element and the C side.

    Between runs the element object owns the state (``get_state``/``set_state``, as the
    master's saving and restoring use it); :meth:`load` copies it into the C struct before a
    run, :meth:`store` back after it. Where ``steps.c`` would refuse a point, it calls
    :meth:`__call__`, which hands the state over and lets the element itself decide (and
    raise). A ``tau(t)`` that is not constant is tabulated on the run's grid points by the
    element's own ``tau``, before the run.
    """

    def __init__(self, element, struct):
        self.element, self.struct = element, struct
        self.ring = np.zeros(element.capacity)
        self.table = np.zeros(0)
        struct.ring, struct.capacity = self.ring.ctypes.data, element.capacity

    def load(self) -> None:
        state, s = self.element.get_state(), self.struct
        self.ring[:] = state["buffer"]
        s.first, s.last = state["first"], state["last"]
        s.has_phi = state["phi"] is not None
        s.phi = 0.0 if state["phi"] is None else state["phi"]

    def store(self) -> None:
        s = self.struct
        self.element.set_state({"buffer": self.ring.tolist(), "first": s.first, "last": s.last,
                                "phi": s.phi if s.has_phi else None})

    def tabulate(self, start: float, step: float, k: int, k_end: int) -> None:
        """``tau(t_i)`` for the steps ``k .. k_end - 1``, by the element's own ``tau``."""
        tau = self.element.tau
        table = []
        for i in range(k, k_end):
            try:
                table.append(float(tau(start + i * step)))
            except (ArithmeticError, ValueError, TypeError):
                table.append(math.nan)  # the element evaluates it again at that point, and raises
        self.table = np.array(table, dtype=float)
        s = self.struct
        s.tau, s.tau_k0, s.tau_n = self.table.ctypes.data, k, len(table)

    def __call__(self, t: float, value: float) -> float:
        self.store()
        try:
            return self.element(t, value)
        finally:
            self.load()


class _Op(Structure):
    _fields_ = [("kind", c_int), ("function", c_void_p), ("component", c_void_p),
                ("vrs", POINTER(c_uint)), ("n", c_size_t), ("offset", c_long),
                ("src", POINTER(c_long)), ("dst", POINTER(c_long)), ("source", c_long),
                ("elements", POINTER(_Element)), ("n_elements", c_long), ("on_status", c_void_p),
                ("release", c_int)]


class _Stepper(Structure):
    _fields_ = [("do_step", c_void_p), ("component", c_void_p), ("on_status", c_void_p), ("release", c_int)]


class _Plan(Structure):
    _fields_ = [("ops", POINTER(_Op)), ("n_ops", c_long), ("steppers", POINTER(_Stepper)),
                ("n_steppers", c_long), ("frame", c_void_p), ("width", c_long), ("rows", c_void_p),
                ("capacity", c_long), ("start", c_double), ("h", c_double), ("k", c_long),
                ("k_end", c_long), ("fill", c_long), ("record_k", c_long), ("every_row", c_long),
                ("report_every", c_long), ("next_report", c_long),
                ("stop", c_void_p), ("flush", c_void_p), ("progress", c_void_p), ("record", POINTER(c_long))]


_library: ctypes.PyDLL | None = None
_reason: str | None = None


def _library_dir() -> Path:
    fmus = Path(cache_dir())
    return fmus.with_name(fmus.name + "-native")


def library() -> ctypes.PyDLL | None:
    """The compiled step runner (compiled on first use), or None: see :func:`unavailable_reason`."""
    global _library, _reason
    if _library is not None or _reason is not None:
        return _library
    if os.environ.get("ADCOSIM_NATIVE_STEPS", "1") == "0":
        _reason = "ADCOSIM_NATIVE_STEPS=0"
        return None
    if not sys.platform.startswith("linux"):
        _reason = f"the step runner is built on Linux only (this is {sys.platform})"
        return None
    key = hashlib.sha256(SOURCE.read_bytes() + LINE.read_bytes() + sysconfig.get_config_var("SOABI").encode()
                         ).hexdigest()[:16]
    try:
        target = _library_dir() / f"steps-{key}.so"
        if not target.is_file():
            from ..packaging.bundle import compile_step_runner  # only to compile, once per source: not at start-up

            _reason = compile_step_runner(SOURCE, target)
    except OSError as exc:
        _reason = f"cannot write the step runner: {exc}"
    if _reason is None:
        try:
            lib = ctypes.PyDLL(str(target))
            lib.adcosim_steps.argtypes = (POINTER(_Plan),)
            lib.adcosim_steps.restype = c_int
            _library = lib
        except (OSError, AttributeError) as exc:
            _reason = f"cannot load the step runner: {exc}"
    return _library


def unavailable_reason() -> str | None:
    """Why the Python body runs instead (None when the step runner is available)."""
    library()
    return _reason


class NativeSteps:
    """One co-simulation's schedule as a plan for ``adcosim_steps``.

    Parameters
    ----------
    lib : ctypes.PyDLL
        From :func:`library`.
    program : list of tuple
        The schedule, in order: ``("read", slave, names, offset)`` and
        ``("write", slave, names, offset, plain, shaped)`` with ``plain`` the frame index
        pairs ``(source, target)`` copied as they are and ``shaped`` the triples
        ``(source, target, elements)``.
    steppers : sequence of tuple
        :meth:`~orchestration.cosim.fmi.FmuSlave.native_do_step` of each FMU, stepped in this order.
        Around the calls of an FMU that is not a pythonfmu one (``runs_python`` false: a C
        FMU), the GIL is released, as ctypes releases it for fmpy's calls: a C FMU's call that
        never returns then holds no lock the signal watchdog needs.
    frame, rows : numpy.ndarray
        The master's frame and recording buffer (``float64``, C order; a row holds the
        recorded columns).
    start, step : float
        ``t_k = start + k * step`` [s].
    every_row : int
        Record every n-th point.
    stop : ctypes.c_int
        The stop flag (non-zero: stop at the next communication point).
    record : sequence of int
        The frame index of each recorded column (a row of ``rows``).

    Attributes
    ----------
    python_elements : list of str
        The elements called as Python objects (``"deadzone on controller.v1 -> plant.u1"``), in schedule order;
        empty when every element runs in C.
    """

    def __init__(self, lib, program, steppers, frame, rows, *, start, step, every_row, stop, record):
        self._lib = lib
        keep = []  # every object the C side points to (by id(): its address in CPython) lives here
        ops = []
        self.python_elements = []
        self._delays = []
        for entry in program:
            kind, slave, names, offset = entry[:4]
            if kind == "write":
                plain, shaped = entry[4], entry[5]
                if plain:
                    src = (c_long * len(plain))(*(i for i, _ in plain))
                    dst = (c_long * len(plain))(*(j for _, j in plain))
                    keep += [src, dst]
                    ops.append(_Op(kind=COPY, n=len(plain), src=src, dst=dst))
                for i, j, chain in shaped:
                    elements = (_Element * len(chain))(*(self._element(e, keep) for e in chain))
                    for n, e in enumerate(chain):
                        if elements[n].kind == ELEMENT_KINDS["delay"]:
                            self._delays.append(_Delay(e, elements[n]))
                            elements[n].object = id(self._delays[-1])
                    keep.append(elements)
                    ops.append(_Op(kind=CHAIN, source=i, offset=j, elements=elements, n_elements=len(chain)))
            function = "fmi2GetReal" if kind == "read" else "fmi2SetReal"
            address, component, vrs, on_status, release = slave.native_call(function, names)
            keep += [vrs, on_status]
            ops.append(_Op(kind=READ if kind == "read" else WRITE, function=address, component=component,
                           vrs=vrs, n=len(names), offset=offset, on_status=id(on_status), release=release))
        keep += [on_status for _, _, on_status, _ in steppers]
        steppers = [_Stepper(do_step=address, component=component, on_status=id(on_status), release=release)
                    for address, component, on_status, release in steppers]
        self._ops = (_Op * max(1, len(ops)))(*ops)
        self._steppers = (_Stepper * max(1, len(steppers)))(*steppers)
        self._keep = keep
        self._frame, self._rows = frame, rows
        self.plan = _Plan(ops=self._ops, n_ops=len(ops), steppers=self._steppers, n_steppers=len(steppers),
                          frame=frame.ctypes.data, width=rows.shape[1], rows=rows.ctypes.data,
                          capacity=rows.shape[0], start=start, h=step, every_row=every_row,
                          stop=ctypes.addressof(stop))
        self._stop = stop
        self._record = (c_long * max(1, len(record)))(*map(int, record))
        self.plan.record = self._record

    def _element(self, element, keep) -> _Element:
        """The C form of one element (its :meth:`native_form`), else a call of the object."""
        form = getattr(element, "native_form", None)
        # a subclass that overrides __call__ but not native_form is called as Python
        owner = next((c for c in type(element).__mro__ if "native_form" in vars(c)), None)
        form = form() if owner is not None and type(element).__call__ is owner.__call__ else None
        if form is not None:
            kind, parameters = form
            return _Element(kind=ELEMENT_KINDS[kind], p=(c_double * 4)(*parameters))
        keep.append(element)
        self.python_elements.append(f"{getattr(element, 'type_name', type(element).__name__)} "
                                    f"on {getattr(element, 'label', '') or '?'}")
        return _Element(kind=0, object=id(element))

    def run(self, k: int, k_end: int, fill: int, record_k: int, *, flush, progress=None,
            next_report: int, report_every: int) -> tuple[int, int, int, bool]:
        """Steps ``k .. k_end - 1``; ``(k, fill, record_k, stopped)`` after them.

        ``flush(fill)`` is called when the recording buffer is full (it empties it);
        ``progress(k)`` at ``next_report``, then every ``report_every`` steps. Exceptions
        raised by a status handler, an element or a callback propagate; ``k``, ``fill`` and
        ``record_k`` are then those of the step that failed (read them from :attr:`plan`).
        """
        p = self.plan
        p.k, p.fill, p.record_k = k, fill, record_k
        p.next_report, p.report_every = next_report, report_every
        p.flush = id(flush)  # both held by this frame for the call
        p.progress = id(progress) if progress is not None else None
        tabulated = [d for d in self._delays if d.element.constant is None]
        chunk = TAU_CHUNK if tabulated else max(1, k_end - k)
        for d in self._delays:
            d.load()
        try:
            code = DONE
            while code == DONE and p.k < k_end:  # in chunks: the tau tables stay small
                p.k_end = min(k_end, p.k + chunk)
                for d in tabulated:
                    d.tabulate(p.start, p.h, p.k, p.k_end)
                code = self._lib.adcosim_steps(ctypes.byref(p))
        finally:
            for d in self._delays:
                d.store()
        return p.k, p.fill, p.record_k, code == STOPPED

