"""The shared FMI 2.0 shell of the adcosim slaves (pythonfmu 0.7).

A slave script subclasses :class:`AdcosimSlave`, registers its variables with
:meth:`~AdcosimSlave.real_parameter`, :meth:`~AdcosimSlave.real_input`,
:meth:`~AdcosimSlave.real_output` (and the Integer/String parameter variants), and implements
the four hooks that delegate to the numerical core:

``_build(params)``
    Build the core objects from the parameter values (a dict name -> value) and validate
    them; raise :class:`fmu_src.errors.ParameterError` on a bad value. Called at
    ``exit_initialization_mode`` and when a saved FMU state brings other parameters.
``_outputs(t)``
    The tuple of output values, in registration order, from the current inputs and core
    states at the communication time ``t`` (s). Pure: it is called when outputs are read
    after inputs changed or a step was taken, and its result is cached until then, so
    reading eight outputs evaluates a control law once.
``_step(t, h)``
    Advance the core over ``[t, t + h]``. May raise
    :class:`fmu_src.errors.NonFiniteStateError`; the shell logs it and the step is refused.
``_core_state()`` / ``_set_core_state(state)``
    The core's JSON-able state (the default: no state).

What the shell does, and the pythonfmu 0.7 behaviour it is built around:

- All variable values live in one list indexed by value reference; ``get_real``/``set_real``
  are a subset check plus a list comprehension (pythonfmu's versions dispatch through an
  ``isinstance`` chain and two lambdas per value).
- Communication time comes from an integer step counter, ``t = t_base + n·h``, re-based only
  when the master changes the step size (by more than :data:`SAME_STEP_TOLERANCE` relative:
  a step a few ulps off ``h`` is ``h``).
- The FMU state (``fmi2Get/Set/SerializeFMUstate``) is the whole value list, the counter and
  the core state; serialized as JSON, whose float ``repr`` round-trips bit for bit.
- The model description gets units, ``<UnitDefinitions>``, output dependencies and
  ``<InitialUnknowns>``, so that ``fmpy.validation.validate_fmu`` finds no problem.
- pythonfmu's runtime turns any Python exception into ``fmi2Fatal``, and a ``False`` from
  ``do_step`` into ``fmi2Discard``. Messages queued with :meth:`log` reach the FMI logger
  callback only if the instance was created with ``loggingOn``. On an exception the runtime
  also releases its references to the instance, its class and its log queue, and releases
  them again in ``fmi2FreeInstance``; the methods it calls are wrapped by
  :func:`_runtime_entry`, which takes one extra reference to each before the exception
  leaves, so the instance survives and is freed once.
- adcosim's loader (``orchestration/packaging/loader.c``) serves the hot calls itself: it takes
  each new instance from ``_adcosim_loader.constructed`` (where ``__init__`` leaves it) and
  calls :meth:`AdcosimSlave._get_real`, :meth:`AdcosimSlave._set_real` and
  :meth:`AdcosimSlave._do_step` directly, with the runtime's statuses and logging rule.
"""

import ctypes
import functools
import json
import math
import sys
import threading
from xml.etree.ElementTree import SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from fmu_src.errors import NonFiniteStateError, ParameterError, StepRefusedError

from .units import BASE_UNITS, unit_definitions

STATE_FORMAT = "adcosim-fmu-state/1"

SAME_STEP_TOLERANCE = 1e-12
"""Relative difference up to which a communication step size is the instance's fixed step
``h`` (both builds; the C runtime's ``ADC_SAME_STEP``). A master that sums its clock and passes
``t(k+1) - t(k)`` (OMSimulator) differs from ``h`` by a few ulps: that step is taken as ``h``
and the counter is not re-based, so the instance's time stays ``t_base + n·h``."""


def _keep_alive_through_runtime_cleanup(slave):
    """Take the references pythonfmu 0.7's runtime drops when a call raises.

    Its ``handle_py_exception`` decrements the references it holds on the instance, its
    class and its log queue, without forgetting them; ``fmi2FreeInstance`` (or
    ``fmi2Reset``) decrements them again. One extra reference each keeps the count right.
    Only done when the runtime created the instance (it passes a ``logger`` argument).
    """
    if not slave._under_runtime:
        return
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = (ctypes.py_object,)
    incref.restype = None
    for obj in (slave, type(slave), slave.log_queue):
        incref(obj)


def _typed_get(allowed, what):
    """A runtime entry ``get_<type>(vrs)``: the stored values, every one in the slave's set
    ``allowed`` (an attribute name), else refused as ``what``."""

    @_runtime_entry
    def get(self, vrs):
        permitted = getattr(self, allowed)
        if not permitted.issuperset(vrs):
            self._refuse(vrs, permitted, what)
        store = self._store
        return [store[vr] for vr in vrs]

    return get


def _typed_set(allowed, what, convert):
    """A runtime entry ``set_<type>(vrs, values)``: stores ``convert(value)``, every one in the
    slave's set ``allowed`` (an attribute name), else refused as ``what``."""

    @_runtime_entry
    def set_(self, vrs, values):
        permitted = getattr(self, allowed)
        if not permitted.issuperset(vrs):
            self._refuse(vrs, permitted, what)
        store = self._store
        for vr, value in zip(vrs, values):
            store[vr] = convert(value)
        self._dirty = True

    return set_


def _runtime_entry(method):
    """Mark ``method`` as called by pythonfmu's runtime: on an exception, keep the instance.

    Only the runtime drops references when a call raises (see
    :func:`_keep_alive_through_runtime_cleanup`); adcosim's loader, which calls
    :meth:`AdcosimSlave._get_real`, :meth:`AdcosimSlave._set_real` and
    :meth:`AdcosimSlave._do_step` itself, drops none, so those are not wrapped.
    """

    @functools.wraps(method)
    def entry(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except BaseException:
            _keep_alive_through_runtime_cleanup(self)
            raise

    return entry


def _copy_json(value):
    """Deep copy of a JSON-like value (dicts, lists, tuples, scalars)."""
    if isinstance(value, dict):
        return {k: _copy_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_copy_json(v) for v in value]
    return value


class AdcosimSlave(Fmi2Slave):
    """Base class of the adcosim slaves: variable registry, fast get/set, state, errors.

    Subclasses call ``super().__init__(**kwargs)``, register their variables, and implement
    the hooks described in the module docstring. ``kwargs`` are pythonfmu's
    (``instance_name``, ``resources``, ``visible``, ``logger``).
    """

    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=1e-3)
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._under_runtime = "logger" in kwargs
        self._store = []
        self._vr_by_name = {}
        self._units = {}
        self._dependencies = {}
        self._parameter_names = []
        self._input_names = []
        self._output_vr_list = []
        self._output_vrs = frozenset()
        self._vrs_by_type = {Real: set(), Integer: set(), String: set()}
        self._real_vrs = frozenset()
        self._integer_vrs = frozenset()
        self._string_vrs = frozenset()
        self._writable = {Real: set(), Integer: set(), String: set()}
        self._writable_real = frozenset()
        self._writable_integer = frozenset()
        self._writable_string = frozenset()
        self._initialized = False
        self._built_parameters = None
        self._dirty = True
        self._t_base = 0.0
        self._h = None
        self._n = 0
        loader = sys.modules.get("_adcosim_loader")
        if loader is not None:  # adcosim's loader takes it and calls the hot methods itself
            loader.constructed[threading.get_ident()] = self

    # -- registration -----------------------------------------------------------------------

    def _register(self, var_class, name, value, causality, variability, unit, description):
        vr = len(self._store)
        self._store.append(value)
        store = self._store
        var = var_class(
            name,
            causality=causality,
            variability=variability,
            description=description,
            getter=lambda: store[vr],
            setter=lambda v: store.__setitem__(vr, v),
        )
        self.register_variable(var)
        self._vr_by_name[name] = vr
        if var.value_reference != vr:
            raise RuntimeError(f"value reference of {name!r} is {var.value_reference}, expected {vr}")
        if unit is not None:
            if unit not in BASE_UNITS:
                raise KeyError(f"unit {unit!r} of {name!r} is not in fmu_shell.units.BASE_UNITS")
            self._units[vr] = unit
        self._vrs_by_type[var_class].add(vr)
        self._freeze_sets()
        return vr

    def _freeze_sets(self):
        self._real_vrs = frozenset(self._vrs_by_type[Real])
        self._integer_vrs = frozenset(self._vrs_by_type[Integer])
        self._string_vrs = frozenset(self._vrs_by_type[String])
        self._writable_real = frozenset(self._writable[Real])
        self._writable_integer = frozenset(self._writable[Integer])
        self._writable_string = frozenset(self._writable[String])
        self._output_vrs = frozenset(self._output_vr_list)
        self._input_real_vrs = tuple(sorted(self._vr_by_name[n] for n in self._input_names
                                            if self._vr_by_name[n] in self._real_vrs))
        outs = self._output_vr_list
        contiguous = bool(outs) and outs == list(range(outs[0], outs[0] + len(outs)))
        self._output_block = slice(outs[0], outs[0] + len(outs)) if contiguous else None
        self._checked_reads = None  # the last value-reference group read: checked already
        self._checked_writes = None  # the same for writes (what is writable changes here)

    def _parameter(self, var_class, name, default, unit, description):
        vr = self._register(var_class, name, default, Fmi2Causality.parameter,
                            Fmi2Variability.fixed, unit, description)
        self._parameter_names.append(name)
        self._set_initialized(False)
        return vr

    def real_parameter(self, name, default, unit, description):
        """Register a fixed Real parameter with its default (float), unit and description."""
        return self._parameter(Real, name, float(default), unit, description)

    def integer_parameter(self, name, default, description):
        """Register a fixed Integer parameter."""
        return self._parameter(Integer, name, int(default), None, description)

    def string_parameter(self, name, default, description):
        """Register a fixed String parameter."""
        return self._parameter(String, name, str(default), None, description)

    def real_input(self, name, start, unit, description):
        """Register a continuous Real input with its start value."""
        vr = self._register(Real, name, float(start), Fmi2Causality.input,
                            Fmi2Variability.continuous, unit, description)
        self._input_names.append(name)
        self._set_initialized(False)
        return vr

    def real_output(self, name, unit, description, depends_on=()):
        """Register a continuous Real output (initial = calculated).

        ``depends_on`` names the inputs the output depends on directly (empty: no direct
        feed-through); it becomes the ``dependencies`` attribute of its ``<Unknown>``.
        """
        vr = self._register(Real, name, 0.0, Fmi2Causality.output,
                            Fmi2Variability.continuous, unit, description)
        unknown = [n for n in depends_on if n not in self._input_names]
        if unknown:
            raise KeyError(f"output {name!r} depends on unregistered inputs {unknown}")
        self._dependencies[vr] = tuple(depends_on)
        self._output_vr_list.append(vr)
        self._freeze_sets()
        return vr

    def vr_of(self, name):
        """Value reference of the variable ``name``."""
        return self._vr_by_name[name]

    def block(self, names):
        """A slice of the value list covering the variables ``names``, which must be
        registered consecutively in that order (e.g. the ten controller inputs)."""
        vrs = [self.vr_of(n) for n in names]
        if vrs != list(range(vrs[0], vrs[0] + len(vrs))):
            raise ValueError(f"variables {names} are not registered consecutively")
        return slice(vrs[0], vrs[0] + len(vrs))

    def parameter_values(self):
        """The current parameter values, a dict name -> value."""
        store, vr_of = self._store, self._vr_by_name
        return {n: store[vr_of[n]] for n in self._parameter_names}

    # -- hooks -------------------------------------------------------------------------------

    def _build(self, params):
        raise NotImplementedError

    def _outputs(self, t):
        raise NotImplementedError

    def _step(self, t, h):
        raise NotImplementedError

    def _core_state(self):
        return None

    def _set_core_state(self, state):
        pass

    # -- time --------------------------------------------------------------------------------

    @property
    def time(self):
        """Current communication time, s: ``t_base + n·h`` from the step counter."""
        if self._h is None:
            return self._t_base
        return self._t_base + self._n * self._h

    # -- FMI life cycle ------------------------------------------------------------------------

    @_runtime_entry
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t_base = float(start_time)
        self._h = None
        self._n = 0
        self._dirty = True

    @_runtime_entry
    def exit_initialization_mode(self):
        self._ensure_built()
        self._set_initialized(True)
        self._dirty = True

    def _set_initialized(self, initialized):
        """Enter (or leave, on restoring an earlier FMU state) the initialized phase, in which
        only inputs may be set: parameters are fixed."""
        self._initialized = initialized
        inputs = {self._vr_by_name[n] for n in self._input_names}
        parameters = {self._vr_by_name[n] for n in self._parameter_names}
        writable = inputs if initialized else inputs | parameters
        for var_class, vrs in self._vrs_by_type.items():
            self._writable[var_class] = vrs & writable
        self._freeze_sets()

    def _ensure_built(self):
        """Build the core if the parameters changed since the last build; log and raise a
        :class:`ParameterError` (or any other error of the core) with status error."""
        params = self.parameter_values()
        if params == self._built_parameters:
            return
        try:
            self._build(params)
        except ParameterError as exc:
            self.log(f"{self.modelName} '{self.instance_name}': {exc}", Fmi2Status.error)
            raise
        except Exception as exc:
            self.log(f"{self.modelName} '{self.instance_name}': cannot build the model: {exc!r}",
                     Fmi2Status.error)
            raise
        self._built_parameters = params
        self._dirty = True

    def _check_step(self, current_time, step_size, t):
        """The step policy of both builds (the C core's ``adc_check_step``): an error for a step
        that is not > 0 and finite or a point that is not the instance's time ``t``; False
        (discard, logged) for a non-finite input; True to go on."""
        if not (step_size > 0.0 and math.isfinite(step_size)):
            self.log(f"communicationStepSize = {step_size!r} is out of range: allowed > 0 and finite",
                     Fmi2Status.error)
            raise ValueError(f"{self.modelName}: communication step size {step_size!r}")
        if not abs(current_time - t) <= 1e-9 * max(abs(t), step_size):
            self.log(f"currentCommunicationPoint = {current_time!r} s is not the instance's time {t!r} s "
                     "(steps must follow each other)", Fmi2Status.error)
            raise ValueError(f"{self.modelName}: communication point {current_time!r} is not {t!r}")
        store = self._store
        for vr in self._input_real_vrs:
            if not math.isfinite(store[vr]):
                self.log(f"t={t!r}: input {self.vars[vr].name!r} = {store[vr]!r} is not finite: "
                         "the step is discarded", Fmi2Status.discard)
                return False
        return True

    def _do_step(self, current_time, step_size):
        if not self._initialized:
            self.log(f"do_step at t={current_time!r} before a successful exit_initialization_mode",
                     Fmi2Status.error)
            raise RuntimeError(f"{self.modelName}: do_step before initialization")
        t = self.time
        if not self._check_step(current_time, step_size, t):
            self._dirty = True
            return False
        h = self._h
        if h is None or (step_size != h and abs(step_size - h) > SAME_STEP_TOLERANCE * h):
            self._t_base, self._h, self._n = current_time, step_size, 0  # the step size changed: re-base
            t = current_time
        else:
            step_size = h  # a step within SAME_STEP_TOLERANCE of h is h
        try:
            self._step(t, step_size)
        except StepRefusedError as exc:
            self.log(f"t={t!r}: {exc}", Fmi2Status.discard)
            self._dirty = True
            return False
        except NonFiniteStateError as exc:
            detail = getattr(exc, "detail", "")
            self.log(f"t={exc.time!r}, variable {exc.variable}, value {exc.value!r}"
                     + (f" ({detail})" if detail else "")
                     + "; the step is refused (fmi2Discard): the FMU cannot continue from this state",
                     Fmi2Status.discard)
            self._dirty = True
            return False
        except Exception as exc:
            self.log(f"t={t!r}: step failed: {exc!r}", Fmi2Status.error)
            raise
        self._n += 1
        self._dirty = True
        return True

    # -- values ------------------------------------------------------------------------------

    def _refresh_outputs(self):
        if not self._initialized:
            self._ensure_built()
        try:
            values = self._outputs(self.time)
        except Exception as exc:
            self.log(f"t={self.time!r}: cannot evaluate the outputs: {exc!r}", Fmi2Status.error)
            raise
        if not all(map(math.isfinite, values)):  # a Real output is never non-finite with status OK
            name, value = next((self.vars[vr].name, v) for vr, v in zip(self._output_vr_list, values)
                               if not math.isfinite(v))
            self.log(f"t={self.time!r}: output {name!r} = {value!r} is not finite: the outputs are refused "
                     "(check the inputs and parameters)", Fmi2Status.error)
            raise ArithmeticError(f"{self.modelName}: output {name} = {value!r}")
        store = self._store
        block = self._output_block
        if block is not None and len(values) == block.stop - block.start:
            store[block] = values
        else:
            for vr, value in zip(self._output_vr_list, values):
                store[vr] = value
        self._dirty = False

    def _refuse(self, vrs, allowed, what):
        bad = [vr for vr in vrs if vr not in allowed]
        names = [self.vars[vr].name if vr in self.vars else f"#{vr}" for vr in bad]
        phase = "after initialization" if self._initialized else "now"
        self.log(f"cannot {what} {names} {phase}", Fmi2Status.error)
        raise TypeError(f"{self.modelName}: cannot {what} value references {bad} ({names})")

    def _get_real(self, vrs):
        if vrs is not self._checked_reads:  # the loader passes one cached tuple per group: checked once
            if not self._real_vrs.issuperset(vrs):
                self._refuse(vrs, self._real_vrs, "get as Real")
            self._reads_outputs = not self._output_vrs.isdisjoint(vrs)
            if type(vrs) is tuple:  # immutable, and held: its identity cannot be reused
                self._checked_reads = vrs
        if self._dirty and self._reads_outputs:
            self._refresh_outputs()
        store = self._store
        return [store[vr] for vr in vrs]

    def _set_real(self, vrs, values):
        if vrs is not self._checked_writes:  # as in _get_real: one cached tuple per group
            if not self._writable_real.issuperset(vrs):
                self._refuse(vrs, self._writable_real, "set as Real")
            first = vrs[0] if len(vrs) else 0
            contiguous = list(vrs) == list(range(first, first + len(vrs)))
            self._write_block = slice(first, first + len(vrs)) if contiguous else None
            if type(vrs) is tuple:
                self._checked_writes = vrs
        block = self._write_block
        if block is not None and len(values) == len(vrs):
            self._store[block] = values
        else:
            store = self._store
            for vr, value in zip(vrs, values):
                store[vr] = value
        self._dirty = True

    do_step = _runtime_entry(_do_step)
    get_real = _runtime_entry(_get_real)
    set_real = _runtime_entry(_set_real)

    get_integer = _typed_get("_integer_vrs", "get as Integer")
    set_integer = _typed_set("_writable_integer", "set as Integer", int)
    get_string = _typed_get("_string_vrs", "get as String")
    set_string = _typed_set("_writable_string", "set as String", str)

    @_runtime_entry
    def get_boolean(self, vrs):
        self._refuse(vrs, frozenset(), "get as Boolean")

    @_runtime_entry
    def set_boolean(self, vrs, values):
        self._refuse(vrs, frozenset(), "set as Boolean")

    # -- FMU state ---------------------------------------------------------------------------

    @_runtime_entry
    def _get_fmu_state(self):
        return {
            "format": STATE_FORMAT,
            "model": self.modelName,
            "values": list(self._store),
            "initialized": self._initialized,
            "t_base": self._t_base,
            "h": self._h,
            "n": self._n,
            "built": self._built_parameters is not None,
            "core": _copy_json(self._core_state()) if self._built_parameters is not None else None,
        }

    @_runtime_entry
    def _set_fmu_state(self, state):
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT or state.get("model") != self.modelName:
            got = state.get("model") if isinstance(state, dict) else type(state).__name__
            self.log(f"not an FMU state of {self.modelName}: {got!r}", Fmi2Status.error)
            raise ValueError(f"not an FMU state of {self.modelName}: {got!r}")
        values = state["values"]
        if len(values) != len(self._store):
            raise ValueError(f"FMU state holds {len(values)} values, {self.modelName} has {len(self._store)}")
        self._store[:] = values
        self._t_base, self._h, self._n = state["t_base"], state["h"], state["n"]
        if state["built"]:
            self._ensure_built()
        else:
            self._built_parameters = None  # a state from before initialization: rebuild then
        if state["core"] is not None:
            try:
                self._set_core_state(_copy_json(state["core"]))
            except Exception as exc:
                self.log(f"cannot restore the core state: {exc!r}", Fmi2Status.error)
                raise
        self._set_initialized(state["initialized"])
        self._dirty = True

    @staticmethod
    def _fmu_state_to_bytes(state):
        return json.dumps(state, separators=(",", ":")).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data):
        return json.loads(data.decode("utf-8"))

    # -- model description -------------------------------------------------------------------

    def to_xml(self, model_options=dict()):
        """pythonfmu's model description plus units, dependencies and initial unknowns."""
        root = super().to_xml(model_options)
        # the binary starts its own interpreter (or joins the host's): no external tool needed
        root.find("CoSimulation").set("needsExecutionTool", "false")
        variables = root.find("ModelVariables")
        for vr, element in enumerate(variables):
            real = element.find("Real")
            if real is None:
                continue
            if vr in self._units:
                real.set("unit", self._units[vr])
            if "start" in real.attrib:
                real.set("start", repr(float(self._store[vr])))
        if self._units:
            position = list(root).index(root.find("CoSimulation")) + 1
            root.insert(position, unit_definitions(self._units.values()))
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        if self._output_vr_list:
            outputs = _sub(structure, "Outputs")
            initial = _sub(structure, "InitialUnknowns")
            for vr in self._output_vr_list:
                deps = " ".join(str(self.vr_of(n) + 1) for n in self._dependencies[vr])
                _sub(outputs, "Unknown", index=str(vr + 1), dependencies=deps)
                _sub(initial, "Unknown", index=str(vr + 1))
        return root


def _sub(parent, tag, **attrib):
    return SubElement(parent, tag, attrib)
