"""The one place that calls FMUs: :class:`FmuSlave`, an FMI 2.0 co-simulation instance, and
:class:`Fmu3Slave`, the same for FMI 3.0 (``FmuSlave(path)`` gives it for an FMI 3.0 FMU).

Every FMI function of every FMU in a co-simulation is called from this module and its
status is checked here, nowhere else: a status of Discard, Error or Fatal raises
:class:`~orchestration.errors.SimulationError` naming the instance, the FMI function, the
communication time and the last messages the FMU logged. Warnings are kept in the
instance's log. An FMU that ends the simulation (FMI 2.0: ``fmi2Discard`` from ``fmi2DoStep``
with ``fmi2GetBooleanStatus(fmi2Terminated)`` true; FMI 3.0: ``terminateSimulation``) raises
:class:`~orchestration.errors.TerminationRequest` instead, which the master turns into the
end of the run.

The hot path (reading outputs, setting inputs, ``fmi2DoStep``) calls the raw ctypes
functions of the shared library with preallocated ctypes arrays of value references and
values, one pair per *connection group* bound once before the run
(:meth:`FmuSlave.bind_outputs`, :meth:`FmuSlave.bind_inputs`); fmpy's convenience wrappers
(which build new ctypes arrays on every call) are not used in the loop. fmpy's private
attributes are read by :func:`fmpy_function` and :func:`fmpy_library` only. What an FMU
declares is read by :mod:`orchestration.cosim.model_description`; the pythonfmu runtime's exit
workaround lives in :mod:`orchestration.cosim.pythonfmu_runtime`.

The slave interface the master relies on (any object providing it works, see
:mod:`orchestration.cosim.master`): ``name``, ``inputs``, ``outputs``, ``feedthrough``,
``initialize(start, stop)``, ``bind_outputs(names, buffer)``, ``bind_inputs(names,
buffer)``, ``do_step(t, h)``, ``get_state()``, ``set_state(state)``,
``free_state(state)``, ``terminate()``, ``close()``.
"""

from __future__ import annotations

import collections
import ctypes
import math
import sys
import zipfile
from ctypes import (byref, c_bool, c_char_p, c_double, c_float, c_int, c_int8, c_int16, c_int32, c_int64,
                    c_size_t, c_uint, c_uint8, c_uint16, c_uint32, c_uint64, c_void_p)
from pathlib import Path
from typing import Any, Callable, Mapping

from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
)

from fmpy.fmi3 import FMU3Slave, fmi3Byte, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

from ..errors import ScenarioError, SimulationError, TerminationRequest
from .extraction import acquire as acquire_extraction
from .model_description import RECORDED_TYPES, coerce_start_value, feedthrough_of, model_description, variables
from .pythonfmu_runtime import release_pythonfmu_runtime

__all__ = ["FmuSlave", "Fmu3Slave", "SimulationError", "fmpy_function", "fmpy_library", "set_log_sink",
           "string_key", "string_text"]

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_READABLE = ("output", "local", "parameter", "calculatedParameter", "input")
_LOG_LENGTH = 50


class _StringTable:
    """Strings held as doubles in the master's frame: each distinct text gets a key.

    The frame is one array of doubles; a String variable's value is held there as the key
    of its text, so that a String output connects to a String input (the key is copied)
    and the master loop stays one loop. Keys are never reused; the table grows with the
    distinct texts seen in the process.
    """

    def __init__(self):
        self._keys: dict[bytes, float] = {}
        self._texts: list[bytes] = []

    def key(self, text: bytes | None) -> float:
        text = text or b""
        key = self._keys.get(text)
        if key is None:
            key = self._keys[text] = float(len(self._texts))
            self._texts.append(text)
        return key

    def text(self, key: float) -> bytes:
        return self._texts[int(key)] if 0 <= key < len(self._texts) else b""


_strings = _StringTable()


def string_key(text: str) -> float:
    """The double a String value ``text`` is held as in the master's frame."""
    return _strings.key(text.encode("utf-8"))


def string_text(key: float) -> str:
    """The String value a frame double :func:`string_key` gave stands for."""
    return _strings.text(key).decode("utf-8", "replace")


def _integer(value) -> int:
    return int(value)


_TYPED = {
    "Real": (c_double, float, float, "Real"),
    "Integer": (c_int, float, _integer, "Integer"),
    "Enumeration": (c_int, float, _integer, "Integer"),
    "Boolean": (c_int, lambda v: 1.0 if v else 0.0, lambda v: 1 if v else 0, "Boolean"),
    "String": (c_char_p, _strings.key, _strings.text, "String"),
}
"""FMI 2.0 type -> (C type of its value array, to the frame's double, from it, the type in the
function names: ``fmi2Get<that>``)."""

_TYPED3 = {
    "Float64": (c_double, float, float, "Float64"),
    "Float32": (c_float, float, float, "Float32"),
    **{f"{sign}Int{bits}": (ctype, float, _integer, f"{sign}Int{bits}")
       for (sign, bits), ctype in {("", 8): c_int8, ("U", 8): c_uint8, ("", 16): c_int16, ("U", 16): c_uint16,
                                   ("", 32): c_int32, ("U", 32): c_uint32, ("", 64): c_int64,
                                   ("U", 64): c_uint64}.items()},
    "Enumeration": (c_int64, float, _integer, "Int64"),
    "Boolean": (c_bool, lambda v: 1.0 if v else 0.0, bool, "Boolean"),
    "String": (c_char_p, _strings.key, _strings.text, "String"),
}
"""FMI 3.0 type -> the same as :data:`_TYPED` (64-bit integers beyond 2**53 are not exact as doubles)."""


_logs: dict[str, collections.deque] = {}
"""Instance name -> its log. fmpy's native logger proxy (which formats the variadic
messages) keeps one Python callback for the whole process, so a single callback
dispatches every message by instance name."""


_log_sink: Callable[[float | None, str, str, str, str], None] | None = None
_log_time: dict[str, float] = {}
"""Instance name -> communication time of its FMI call in progress (tracked for the sink only)."""


def set_log_sink(sink):
    """Also send every FMU log message to ``sink(time, instance, status, category, message)``.

    ``time`` [s] is the communication time of the FMI call that logged (the step's start
    for ``fmi2DoStep``), None before the instance is initialized. Returns the previous sink;
    ``None`` removes it. Instances initialized while a sink is set track their time.
    """
    global _log_sink
    previous, _log_sink = _log_sink, sink
    return previous


def _dispatch_log(env, instance_name, status, category, message) -> None:
    name = instance_name.decode("utf-8", "replace") if instance_name else ""
    text = message.decode("utf-8", "replace") if message else ""
    label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
    log = _logs.get(name)
    if log is not None:
        log.append((label, text))
    if _log_sink is not None:
        _log_sink(_log_time.get(name), name, label,
                  category.decode("utf-8", "replace") if category else "", text)


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)

_environments: dict[int, bytes] = {}
"""FMI 3.0: instance environment (a number) -> instance name; its logger gets no name."""


def _dispatch_log3(env, status, category, message) -> None:
    _dispatch_log(None, _environments.get(env or 0, b""), status, category, message)


_LOGGER3 = fmi3LogMessageCallback(_dispatch_log3)


def fmpy_function(fmu: FMU2Slave, function: str) -> Callable:
    """fmpy's ctypes wrapper of an FMI function, with argument types (private ``_functions``).

    fmpy 0.3.26 and later keep them in ``FMU2Slave._functions``; before, fmpy set the argument
    types on the library's own function objects (``fmu.dll.<name>``, cached by ctypes) and
    kept only its checking wrappers: both layouts are read here. This and
    :func:`fmpy_library` are the only readers of fmpy's private attributes
    (``tests/test_fmi_private.py`` fails with a clear message when fmpy renames them).
    """
    functions = getattr(fmu, "_functions", None)
    if functions is not None:
        return functions[function]
    return getattr(fmu.dll, function)


def fmpy_library(fmu: FMU2Slave) -> ctypes.CDLL:
    """The FMU's loaded shared library (fmpy's ``FMU2Slave.dll``)."""
    return fmu.dll


def is_pythonfmu(md) -> bool:
    """Whether the model description ``md`` is a pythonfmu FMU's (its ``generationTool``)."""
    return "PythonFMU" in (md.generationTool or "")


def check_loadable(path, md) -> None:
    """Refuse, before any of its code runs, an FMU that would crash the process when loaded.

    A pythonfmu FMU keeps its Python slave in ``resources/`` (named by
    ``resources/slavemodule.txt``); pythonfmu 0.7's runtime dereferences a missing one and
    the process dies with a segmentation fault (exit 139). Also refused: no binary for
    this platform.

    Raises
    ------
    ScenarioError
        Naming the file and what is missing.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (OSError, zipfile.BadZipFile) as exc:
        raise ScenarioError(str(path), "", f"not a readable FMU (zip) file: {exc}") from None
    identifier = md.coSimulation.modelIdentifier
    platform = "x86_64-linux" if md.fmiVersion.startswith("3.") else "linux64"  # FMI 3.0 names it so
    if sys.platform.startswith("linux") and f"binaries/{platform}/{identifier}.so" not in names:
        raise ScenarioError(str(path), "", f"has no binaries/{platform}/{identifier}.so for this platform")
    if is_pythonfmu(md) and "resources/slavemodule.txt" not in names:
        raise ScenarioError(str(path), "", "is a pythonfmu FMU without resources/slavemodule.txt "
                            "(its Python slave): refused, its runtime would crash the process")


class FmuSlave:
    """One instance of an FMI 2.0 co-simulation FMU, loaded through fmpy.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.fmu`` file.
    name : str
        Instance name (used in every error message).
    parameters : mapping of str to value, optional
        Start values set after instantiation, before initialization. Checked here
        against the model description (unknown names and type mismatches raise
        ``KeyError`` / ``TypeError``).
    logging_on : bool, optional
        Passed to ``fmi2Instantiate``; the messages are kept in :attr:`log`.

    Notes
    -----
    Lifecycle, in order: construction (reads the model description, no FMU code runs),
    :meth:`initialize` (extract, load, instantiate, set parameters, initialize),
    :meth:`bind_outputs` / :meth:`bind_inputs`, then any number of :meth:`do_step`,
    then :meth:`terminate` and :meth:`close` (always; also after an error).
    """

    _PREFIX = "fmi2"
    _TYPES = _TYPED
    _REAL = "Real"
    _SIZED = False
    """Whether the get/set functions take the number of values after the values (FMI 3.0)."""
    _NAMES: dict[str, str] = {}
    """FMI 2.0 function name -> this version's, for the calls whose arguments agree."""
    string_text = staticmethod(string_text)
    """The text a String variable's frame key stands for (the master records that)."""

    def __new__(cls, path, *args, **kwargs):
        """An FMI 3.0 FMU gets an :class:`Fmu3Slave` (the same interface); a subclass of
        :class:`FmuSlave` (e.g. a warm-starting one) gets itself on top of :class:`Fmu3Slave`."""
        if not issubclass(cls, Fmu3Slave) and model_description(path).fmiVersion.startswith("3."):
            cls = _on_fmi3(cls)
        return super().__new__(cls)

    def __init__(self, path, name: str, parameters: Mapping[str, Any] | None = None,
                 *, logging_on: bool = True):
        self.path = Path(path)
        self.name = name
        self.model_description = md = model_description(self.path)
        if md.coSimulation is None:
            raise TypeError(f"{self.path} does not support co-simulation")
        self.model_identifier = md.coSimulation.modelIdentifier
        check_loadable(self.path, md)
        self.variables = {v.name: v for v in md.modelVariables}
        self.inputs = tuple(variables(md, "input"))
        self.outputs = tuple(variables(md, "output"))
        self.feedthrough = feedthrough_of(md)
        self.texts = frozenset(v.name for v in md.modelVariables
                               if v.type not in RECORDED_TYPES or getattr(v, "dimensions", None))
        """The variables not recorded (FMI 3.0 Binary, Clock, arrays)."""
        self.strings = frozenset(v.name for v in md.modelVariables if v.type == "String")
        """The String variables: held in the frame as keys, recorded as their text (:attr:`string_text`)."""
        self.runs_python = is_pythonfmu(md)
        """A pythonfmu FMU: its binary runs its slave in this process's Python (holding the GIL)."""
        self.parameters = {}
        for key, value in (parameters or {}).items():
            self.parameters[key] = self._check_parameter(key, value)
        self.log: collections.deque = collections.deque(maxlen=_LOG_LENGTH)
        self._logging_on = logging_on
        self._unzipdir: str | None = None
        self._extraction = None  # orchestration.cosim.extraction.Extraction: the cached unzip in use
        self._fmu: FMU2Slave | None = None
        self._component: c_void_p | None = None
        self._initialized = False
        self._states: list[c_void_p] = []

    # -- parameters ---------------------------------------------------------------------

    def _check_parameter(self, key: str, value):
        variable = self.variables.get(key)
        if variable is None or variable.causality != "parameter":
            allowed = ", ".join(variables(self.model_description, "parameter"))
            raise KeyError(
                f"{self.model_identifier} has no parameter {key!r}; parameters are: {allowed}"
            )
        try:
            return coerce_start_value(variable, value)
        except TypeError as exc:
            raise TypeError(f"parameter {key!r} of {self.model_identifier} {exc}") from None
        except ValueError as exc:
            raise ValueError(f"parameter {key!r} of {self.model_identifier}: {exc}") from None

    # -- the choke point ----------------------------------------------------------------

    def _status(self, function: str, time: float | None, status: int) -> None:
        """Handle a non-OK status: keep warnings, raise for anything worse (a Discard of
        ``fmi2DoStep`` with which the FMU ends the simulation: :class:`TerminationRequest`)."""
        if status == 1:
            self.log.append(("Warning", f"{function} returned Warning"))
            return
        if status == 2 and function == "fmi2DoStep" and (reached := self._asks_to_terminate(time)) is not None:
            raise TerminationRequest(self.name, time, reached)
        label = _STATUS[status] if 0 <= status < len(_STATUS) else f"illegal status {status}"
        errors = [m for s, m in self.log if s in ("Error", "Fatal", "Discard", "Warning")]
        detail = f"status {label}"
        if errors:
            detail += "; FMU log: " + " | ".join(errors[-3:])
        raise SimulationError(self.name, function, time, detail)

    def _asks_to_terminate(self, time: float) -> float | None:
        """After a Discard of ``fmi2DoStep`` from ``time``: the time the FMU reached if it ends
        the simulation, the FMI 2.0 way (``fmi2GetBooleanStatus(fmi2Terminated)`` true, with
        ``fmi2LastSuccessfulTime`` past ``time``), else None (the Discard stays a failure).

        The last successful time tells a refused step from an end: pythonfmu's runtime says
        "terminated" for every refused step (a ``do_step`` that returned False), with the
        step's start as its last successful time; the Reference FMU Stair reaches the end of
        its step. An FMU without ``fmi2GetRealStatus`` is taken to have reached it (NaN).
        """
        value, last = c_int(0), c_double(math.nan)
        try:
            asked = self._raw("fmi2GetBooleanStatus")(self._component, c_int(3), byref(value))  # fmi2Terminated
            if asked != 0 or not value.value:
                return None
            if self._raw("fmi2GetRealStatus")(self._component, c_int(2), byref(last)) != 0:  # fmi2LastSuccessfulTime
                last.value = math.nan
        except (AttributeError, OSError):  # not exported
            return None
        return None if last.value <= time else last.value

    def _call(self, function: str, time: float | None, *args) -> None:
        """Call one FMI function (lifecycle, not the hot path) and check its status."""
        function = self._NAMES.get(function, function)
        status = fmpy_function(self._fmu, function)(*args)
        if status:
            self._status(function, time, status)

    # -- lifecycle ----------------------------------------------------------------------

    def initialize(self, start: float, stop: float | None = None) -> None:
        """Instantiate the FMU, set its parameters and run its initialization.

        Parameters
        ----------
        start : float
            Start time of the experiment [s].
        stop : float, optional
            Stop time of the experiment [s] (declared to the FMU).
        """
        md = self.model_description
        if self._extraction is not None:  # initialized again without close: one use at a time
            self._extraction.release()
        self._extraction = acquire_extraction(self.path)  # once per FMU content, shared
        self._unzipdir = self._extraction.directory
        try:
            self._fmu = FMU2Slave(
                guid=md.guid,
                unzipDirectory=self._unzipdir,
                modelIdentifier=self.model_identifier,
                instanceName=self.name,
            )
        except Exception as exc:
            self._extraction.release()
            self._extraction = self._unzipdir = None
            raise SimulationError(self.name, "load shared library", None, str(exc)) from exc
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _LOGGER
        _logs[self.name] = self.log
        _log_time[self.name] = start
        from fmpy.logging import addLoggerProxy  # loads a native helper: import late

        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(callbacks))
        self._callbacks = callbacks
        resources = Path(self._unzipdir, "resources").as_uri()
        ptr = fmpy_function(self._fmu, "fmi2Instantiate")(
            self.name.encode(), fmi2CoSimulation, md.guid.encode(), resources.encode(),
            byref(callbacks), 0, 1 if self._logging_on else 0,
        )
        if not ptr:
            raise SimulationError(self.name, "fmi2Instantiate", None,
                                  "returned NULL" + self._log_tail())
        self._component = c = c_void_p(ptr)
        self._fmu.component = c
        self._enter_initialization(start, stop)

    def _enter_initialization(self, start: float, stop: float | None) -> None:
        """Parameters, ``fmi2SetupExperiment`` and initialization of an instantiated FMU."""
        c = self._component
        _log_time[self.name] = start  # a warm start (after reset) logs at its own start time
        self._set_start_values(start)
        self._call("fmi2SetupExperiment", start, c, 0, 0.0, start,
                   0 if stop is None else 1, 0.0 if stop is None else float(stop))
        self._call("fmi2EnterInitializationMode", start, c)
        self._call("fmi2ExitInitializationMode", start, c)
        self._initialized = True
        self._bind_do_step()

    def reset(self) -> None:
        """Return the loaded instance to its just-instantiated state (``fmi2Reset``).

        The library stays loaded and the instance allocated: :meth:`initialize` then only
        sets :attr:`parameters` and runs the initialization again (a warm start, used by the
        study workers, :mod:`orchestration.studies.parallel`). Allowed after :meth:`terminate` or
        after a step; an instance that returned Fatal must be closed instead.

        Raises
        ------
        SimulationError
            If the instance was never instantiated, or ``fmi2Reset`` fails.
        """
        if self._component is None or self._fmu is None:
            raise SimulationError(self.name, "fmi2Reset", None, "instance not instantiated")
        self._initialized = False
        _logs[self.name] = self.log  # the log dispatch follows the instance in use
        self._call("fmi2Reset", None, self._component)

    def _log_tail(self) -> str:
        return ("; FMU log: " + " | ".join(m for _, m in list(self.log)[-3:])) if self.log else ""

    def _set_start_values(self, time: float) -> None:
        c = self._component
        for key, value in self.parameters.items():
            variable = self.variables[key]
            vr = (c_uint * 1)(variable.valueReference)
            kind = variable.type
            if kind == "Real":
                self._call("fmi2SetReal", time, c, vr, 1, (c_double * 1)(value))
            elif kind in ("Integer", "Enumeration"):
                self._call("fmi2SetInteger", time, c, vr, 1, (c_int * 1)(value))
            elif kind == "Boolean":
                self._call("fmi2SetBoolean", time, c, vr, 1, (c_int * 1)(1 if value else 0))
            else:
                self._call("fmi2SetString", time, c, vr, 1, (c_char_p * 1)(value.encode()))

    def _raw(self, function: str):
        """A fresh ctypes pointer to ``function`` without argument conversion.

        fmpy's function objects carry ``argtypes``, whose per-call conversion of arrays
        costs about 0.6 us; the hot path passes ready ctypes objects instead.
        """
        raw = fmpy_library(self._fmu)[function]
        raw.argtypes = None
        raw.restype = c_int
        return raw

    def _bind_do_step(self) -> None:
        raw = self._raw("fmi2DoStep")
        c = self._component
        status_of = self._status
        real = c_double
        no_set_prior = c_int(1)

        def do_step(t: float, h: float) -> None:
            status = raw(c, real(t), real(h), no_set_prior)
            if status:
                status_of("fmi2DoStep", t, status)

        if _log_sink is not None:  # the sink wants the time: track it (not on the plain hot path)
            untimed, name = do_step, self.name

            def do_step(t: float, h: float) -> None:
                _log_time[name] = t
                untimed(t, h)

        self.do_step = do_step

    def do_step(self, t: float, h: float) -> None:  # replaced per instance by _bind_do_step
        """Advance the FMU from ``t`` to ``t + h`` [s] (``fmi2DoStep``)."""
        raise SimulationError(self.name, "fmi2DoStep", t, "instance not initialized")

    def terminate(self) -> None:
        """Call ``fmi2Terminate`` (once, if initialized)."""
        if self._initialized:
            self._initialized = False
            self._call("fmi2Terminate", None, self._component)

    def close(self) -> None:
        """Free the instance and its states, unload the library, release the extraction."""
        fmu = self._fmu
        if fmu is not None:
            self._fmu = None
            try:
                if self._component is not None:
                    names = self._NAMES
                    for state in self._states:
                        fmpy_function(fmu, names.get("fmi2FreeFMUstate", "fmi2FreeFMUstate"))(
                            self._component, byref(state))
                    self._states.clear()
                    fmpy_function(fmu, names.get("fmi2FreeInstance", "fmi2FreeInstance"))(self._component)
                    self._component = None
                release_pythonfmu_runtime(fmpy_library(fmu))
                fmu.freeLibrary()
            except Exception:  # pragma: no cover - best effort clean-up
                pass
        if _logs.get(self.name) is self.log:
            del _logs[self.name]
        if self._extraction is not None:
            self._extraction.release()  # the cache entry stays for the next run
            self._extraction = None
        self._unzipdir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        try:
            if exc[0] is None:
                self.terminate()
        finally:
            self.close()

    # -- connection groups (hot path) ---------------------------------------------------

    def _value_references(self, names, causalities) -> ctypes.Array:
        refs = []
        for name in names:
            variable = self.variables.get(name)
            if variable is None or variable.causality not in causalities:
                raise KeyError(f"{self.name} ({self.model_identifier}) has no "
                               f"{'/'.join(causalities)} {name!r}")
            if variable.type not in self._TYPES or getattr(variable, "dimensions", None):
                raise TypeError(f"{self.name}.{name} is {variable.type}"
                                f"{' (an array)' if getattr(variable, 'dimensions', None) else ''}, "
                                "which cannot be connected")
            refs.append(variable.valueReference)
        return (c_uint * len(refs))(*refs)

    def real_only(self, names) -> bool:
        """Whether every variable of ``names`` is a Real (the hot path, and the step runner in C)."""
        return all(self.variables[name].type == self._REAL for name in names)

    def bind_outputs(self, names, buffer) -> Callable[[float], None]:
        """Bind a group of variables to read into ``buffer`` in one call per FMI type.

        Parameters
        ----------
        names : sequence of str
            Output (or other readable) variable names.
        buffer : ctypes array of c_double
            Preallocated, ``len(names)`` long; filled in place by each call. Integer,
            Enumeration and Boolean values are held as exact doubles, a String as its key
            in the process's string table (:func:`string_key`).

        Returns
        -------
        callable
            ``read(t)``: one ``fmi2GetReal`` (and one ``fmi2GetInteger``/``Boolean``/``String``
            per other type present) at communication time ``t`` [s] (used only in error
            messages).
        """
        if self.real_only(names):
            return self._bind_real(f"{self._PREFIX}Get{self._REAL}", names, buffer, _READABLE)
        return self._bind_typed("Get", names, buffer, _READABLE)

    def bind_inputs(self, names, buffer) -> Callable[[float], None]:
        """Bind a group of inputs to be set from ``buffer`` in one call per FMI type.

        Parameters
        ----------
        names : sequence of str
            Input variable names.
        buffer : ctypes array of c_double
            Preallocated, ``len(names)`` long; the master fills it before each call (the
            values as :meth:`bind_outputs` holds them).

        Returns
        -------
        callable
            ``write(t)``: one ``fmi2SetReal`` (and one per other type present) at
            communication time ``t`` [s].
        """
        if self.real_only(names):
            return self._bind_real(f"{self._PREFIX}Set{self._REAL}", names, buffer, ("input",))
        return self._bind_typed("Set", names, buffer, ("input",))

    def _bind_real(self, function, names, buffer, causalities) -> Callable[[float], None]:
        """``call(t)``: one ``function`` (``fmi2GetReal``/``fmi2SetReal``) on ``buffer``, status checked."""
        n = c_size_t(len(names))
        vrs = self._value_references(names, causalities)
        raw = self._raw(function)
        c = self._component
        status_of = self._status

        if self._SIZED:
            def call(t: float) -> None:
                status = raw(c, vrs, n, buffer, n)
                if status:
                    status_of(function, t, status)

            return call

        def call(t: float) -> None:
            status = raw(c, vrs, n, buffer)
            if status:
                status_of(function, t, status)

        return call

    def _bind_typed(self, direction: str, names, buffer, causalities) -> Callable[[float], None]:
        """The general path: one ``fmi2<direction><Type>`` per FMI type in the group, each
        value converted between its C type and the double it is held as in ``buffer``."""
        self._value_references(names, causalities)  # checks names and causalities
        calls = []
        for kind, (ctype, to_double, from_double, typename) in self._TYPES.items():
            positions = [i for i, name in enumerate(names) if self.variables[name].type == kind]
            if not positions:
                continue
            function = f"{self._PREFIX}{direction}{typename}"
            vrs = (c_uint * len(positions))(*(self.variables[names[i]].valueReference
                                              for i in positions))
            calls.append((function, self._raw(function), vrs, c_size_t(len(positions)),
                          (ctype * len(positions))(), positions, to_double, from_double))
        c = self._component
        status_of = self._status
        if self._SIZED:  # (instance, vrs, nvr, values, nValues): scalars only, nValues = nvr
            calls = [(f, lambda c, vrs, n, values, raw=raw: raw(c, vrs, n, values, n), *rest)
                     for f, raw, *rest in calls]

        def get(t: float) -> None:
            for function, raw, vrs, n, values, positions, to_double, _ in calls:
                status = raw(c, vrs, n, values)
                if status:
                    status_of(function, t, status)
                for i, value in zip(positions, values):
                    buffer[i] = to_double(value)

        def set_(t: float) -> None:
            for function, raw, vrs, n, values, positions, _, from_double in calls:
                for j, i in enumerate(positions):
                    values[j] = from_double(buffer[i])
                status = raw(c, vrs, n, values)
                if status:
                    status_of(function, t, status)

        return get if direction == "Get" else set_

    def native_call(self, function: str, names) -> tuple[int, int, ctypes.Array, Callable]:
        """What :mod:`orchestration.cosim.native_steps` needs to call ``function`` on a group itself.

        Parameters
        ----------
        function : {"fmi2GetReal", "fmi2SetReal"}
        names : sequence of str
            The group's variables (checked as :meth:`bind_outputs` / :meth:`bind_inputs` do).

        Returns
        -------
        tuple
            ``(function address, component address, value references, on_status, release)``;
            ``on_status(t, status)`` is this choke point's handling of a non-OK status,
            ``release``: the step runner releases the GIL around the call (not :attr:`runs_python`).
        """
        causalities = _READABLE if function == "fmi2GetReal" else ("input",)
        if not self.real_only(names):
            raise TypeError(f"{self.name}: the step runner calls {function} on Real groups only")
        vrs = self._value_references(names, causalities)
        address = ctypes.cast(self._raw(function), c_void_p).value

        def on_status(t: float, status: int) -> None:
            self._status(function, t, status)

        return address, self._component.value, vrs, on_status, not self.runs_python

    def native_do_step(self) -> tuple[int, int, Callable] | None:
        """``(fmi2DoStep address, component address, on_status, release)``, as
        :meth:`native_call`, with ``release``: the step runner releases the GIL around the
        call (not :attr:`runs_python`); None while a log sink wants each step's time
        (:func:`set_log_sink`)."""
        if _log_sink is not None:
            return None

        def on_status(t: float, status: int) -> None:
            self._status("fmi2DoStep", t, status)

        return (ctypes.cast(self._raw("fmi2DoStep"), c_void_p).value, self._component.value, on_status,
                not self.runs_python)

    def get_real(self, names, time: float | None = None) -> list[float]:
        """Read Real variables (slow path: diagnostics and tests)."""
        buffer = (c_double * len(names))()
        self.bind_outputs(names, buffer)(time)
        return list(buffer)

    # -- FMU state ----------------------------------------------------------------------

    def get_state(self) -> c_void_p:
        """Save the FMU state (``fmi2GetFMUstate``); free it with :meth:`free_state`."""
        state = c_void_p()
        self._call("fmi2GetFMUstate", None, self._component, byref(state))
        self._states.append(state)
        return state

    def set_state(self, state: c_void_p) -> None:
        """Restore a state saved by :meth:`get_state` (``fmi2SetFMUstate``)."""
        self._call("fmi2SetFMUstate", None, self._component, state)

    def free_state(self, state: c_void_p) -> None:
        """Release a state saved by :meth:`get_state` (``fmi2FreeFMUstate``)."""
        for i, held in enumerate(self._states):
            if held is state:
                del self._states[i]
                self._call("fmi2FreeFMUstate", None, self._component, byref(state))
                return

    def serialize_state(self, state: c_void_p) -> bytes:
        """Serialize a saved state to bytes (``fmi2SerializeFMUstate``)."""
        size = c_size_t()
        c = self._component
        self._call("fmi2SerializedFMUstateSize", None, c, state, byref(size))
        data = ctypes.create_string_buffer(size.value)
        self._call("fmi2SerializeFMUstate", None, c, state, self._bytes(data), size)
        return data.raw

    def deserialize_state(self, data: bytes) -> c_void_p:
        """Turn bytes from :meth:`serialize_state` into a state for :meth:`set_state`."""
        state = c_void_p()
        buffer = ctypes.create_string_buffer(data, len(data))
        self._call("fmi2DeSerializeFMUstate", None, self._component, self._bytes(buffer), len(data),
                   byref(state))
        self._states.append(state)
        return state

    @staticmethod
    def _bytes(buffer):
        """A byte buffer as the serialization functions take it (FMI 2.0: ``fmi2Byte*``, a char array)."""
        return buffer

    def __repr__(self) -> str:
        return f"FmuSlave({self.name!r}, {self.model_identifier}, {str(self.path)!r})"


class Fmu3Slave(FmuSlave):
    """One instance of an FMI 3.0 co-simulation FMU, loaded through fmpy's FMI 3.0 interface.

    ``FmuSlave(path, ...)`` gives one for an FMI 3.0 FMU; the interface, the lifecycle and the
    choke point are :class:`FmuSlave`'s. Instantiated with ``eventModeUsed`` and
    ``earlyReturnAllowed`` off (no event mode: a step runs to its end), Float64/Float32, the
    integer types, Boolean, String and Enumeration variables (scalars); a step after which the
    FMU asks to terminate (``terminateSimulation``) raises :class:`TerminationRequest`, and the
    master ends the run there. Its loop body is the Python one (the step runner
    in C calls FMI 2.0 signatures).
    """

    _PREFIX = "fmi3"
    _TYPES = _TYPED3
    _REAL = "Float64"
    _SIZED = True
    _NAMES = {"fmi2Terminate": "fmi3Terminate", "fmi2Reset": "fmi3Reset", "fmi2FreeInstance": "fmi3FreeInstance",
              "fmi2GetFMUstate": "fmi3GetFMUState", "fmi2SetFMUstate": "fmi3SetFMUState",
              "fmi2FreeFMUstate": "fmi3FreeFMUState", "fmi2SerializedFMUstateSize": "fmi3SerializedFMUStateSize",
              "fmi2SerializeFMUstate": "fmi3SerializeFMUState", "fmi2DeSerializeFMUstate": "fmi3DeserializeFMUState"}
    native_call = None  # the Python body runs (see the class docstring)

    def initialize(self, start: float, stop: float | None = None) -> None:
        """Instantiate (``fmi3InstantiateCoSimulation``), set the parameters, initialize."""
        md = self.model_description
        if self._extraction is not None:
            self._extraction.release()
        self._extraction = acquire_extraction(self.path)
        self._unzipdir = self._extraction.directory
        try:
            self._fmu = FMU3Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                                  modelIdentifier=self.model_identifier, instanceName=self.name)
        except Exception as exc:
            self._extraction.release()
            self._extraction = self._unzipdir = None
            raise SimulationError(self.name, "load shared library", None, str(exc)) from exc
        _logs[self.name] = self.log
        _log_time[self.name] = start
        env = id(self)
        _environments[env] = self.name.encode()
        self._no_update = fmi3IntermediateUpdateCallback()
        resources = str(Path(self._unzipdir, "resources")) + "/"
        ptr = fmpy_function(self._fmu, "fmi3InstantiateCoSimulation")(
            self.name.encode(), md.guid.encode(), resources.encode(), False, self._logging_on,
            False, False, None, 0, c_void_p(env), _LOGGER3, self._no_update)
        if not ptr:
            raise SimulationError(self.name, "fmi3InstantiateCoSimulation", None, "returned NULL" + self._log_tail())
        self._component = c = c_void_p(ptr)
        self._fmu.component = c
        self._enter_initialization(start, stop)

    def _enter_initialization(self, start: float, stop: float | None) -> None:
        _log_time[self.name] = start
        self._set_start_values(start)
        self._call("fmi3EnterInitializationMode", start, self._component, False, 0.0, start,
                   stop is not None, 0.0 if stop is None else float(stop))
        self._call("fmi3ExitInitializationMode", start, self._component)
        self._initialized = True
        self._bind_do_step()

    def _set_start_values(self, time: float) -> None:
        c = self._component
        for key, value in self.parameters.items():
            variable = self.variables[key]
            ctype, _, from_value, typename = self._TYPES[variable.type]
            value = value.encode() if isinstance(value, str) else from_value(value)
            self._call(f"fmi3Set{typename}", time, c, (c_uint * 1)(variable.valueReference), 1,
                       (ctype * 1)(value), 1)

    def _bind_do_step(self) -> None:
        raw = self._raw("fmi3DoStep")
        c = self._component
        status_of = self._status
        real, no_set_prior = c_double, c_bool(True)
        event, terminate, early, last = c_bool(), c_bool(), c_bool(), c_double()
        refs = byref(event), byref(terminate), byref(early), byref(last)
        name = self.name

        def do_step(t: float, h: float) -> None:
            if _log_sink is not None:
                _log_time[name] = t
            status = raw(c, real(t), real(h), no_set_prior, *refs)
            if status:
                status_of("fmi3DoStep", t, status)
            if terminate.value:
                raise TerminationRequest(name, t)

        self.do_step = do_step

    def native_do_step(self):
        return None

    @staticmethod
    def _bytes(buffer):
        return ctypes.cast(buffer, ctypes.POINTER(fmi3Byte))  # fmpy's fmi3Byte: c_uint8, before 0.3.25 c_char

    def close(self) -> None:
        super().close()
        _environments.pop(id(self), None)


_FMI3_CLASSES: dict[type, type] = {}


def _on_fmi3(cls: type) -> type:
    """``cls`` (FmuSlave or a subclass) for an FMI 3.0 FMU: its own methods first, then
    :class:`Fmu3Slave`'s, then :class:`FmuSlave`'s (one class per ``cls``)."""
    if cls is FmuSlave:
        return Fmu3Slave
    if cls not in _FMI3_CLASSES:
        _FMI3_CLASSES[cls] = type(cls.__name__, (cls, Fmu3Slave),
                                  {"__module__": cls.__module__, "__doc__": cls.__doc__})
    return _FMI3_CLASSES[cls]
