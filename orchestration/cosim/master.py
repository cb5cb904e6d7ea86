"""The co-simulation master: one loop, two coupling algorithms.

Roles (after libcosim): a *slave* is one model instance (an :class:`~orchestration.cosim.fmi.FmuSlave`
or any object with the same interface, e.g. a mock built from plain Python in the tests);
a *connection* carries an output to an input through a chain of connection elements
(:mod:`orchestration.cosim.elements`); an *algorithm* decides the order in which inputs are set
and outputs are read at a communication point; the :class:`CoSimulation` owns them all,
runs the one master loop and records into a preallocated numpy array: every row, or
one chunk at a time handed to a sink (:meth:`CoSimulation.stream_to`) so that memory does
not grow with the run length.

Semantics at the communication point ``t_k = start + k*H`` (``k`` an integer counter;
MODEL.md section 7), for both algorithms:

1. the schedule of the algorithm runs: it reads outputs and sets inputs (elements applied
   on the way, once per connection per point);
2. every value read or delivered at ``t_k`` is recorded (row ``k``);
3. every slave does ``doStep(t_k, H)`` (skipped at the final point ``t_N = stop``).

Gauss-Seidel first reads every output without direct feed-through (states at ``t_k``),
then, for each slave in the topological order of the feed-through graph, sets its
inputs and reads its outputs that depend on them. A controller thus sees
``q(t_k)`` and the plant receives ``u(t_k) = dz(law(q(t_k), ...))``: no artificial delay.
Jacobi reads every output first (a controller's output is then computed from the inputs
it received at ``t_{k-1}``), then sets every input: the one-step-delayed variant.

Slave interface (what the master calls, in this order): ``name``, ``inputs``,
``outputs``, ``feedthrough`` (output -> inputs it depends on), ``initialize(start,
stop)``, ``bind_outputs(names, buffer) -> read(t)``, ``bind_inputs(names, buffer) ->
write(t)`` (``buffer`` a ctypes ``c_double`` array the master owns), ``do_step(t, h)``,
``get_state()``, ``set_state(state)``, ``free_state(state)``, ``terminate()``,
``close()``. Slaves that also offer ``native_call``/``native_do_step`` (FMUs) have the
loop's body run in C by :mod:`orchestration.cosim.native_steps`: the same schedule, the same
calls, without the Python between them.
"""

from __future__ import annotations

import ctypes
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Sequence, Union

import numpy as np

from ..errors import AlgebraicLoopError, DivergenceError, ElementError, SimulationError, TerminationRequest
from .graph import gauss_seidel_order
from .native_steps import NativeSteps, library as native_library, unavailable_reason
from ..outputs.results import SimulationResult

__all__ = [
    "Connection",
    "CoSimulation",
    "CoSimulationState",
    "GaussSeidel",
    "Jacobi",
    "Operation",
    "ReadOutputs",
    "SetInputs",
    "StopFlag",
    "ALGORITHMS",
    "algorithm_class",
]

Progress = Callable[[int, int], None]


class StopFlag:
    """``flag[0] = True`` (e.g. from a signal handler) stops the loop at the next communication
    point; an ``int`` in C memory, so that the step runner in C reads it too."""

    __slots__ = ("value",)

    def __init__(self):
        self.value = ctypes.c_int(0)

    def __getitem__(self, index: int) -> bool:
        return bool((self.value.value, )[index])

    def __setitem__(self, index: int, stop) -> None:
        if index != 0:
            raise IndexError(index)
        self.value.value = 1 if stop else 0


@dataclass(frozen=True)
class Connection:
    """A signal from an output to an input, through a chain of elements.

    Parameters
    ----------
    source : str
        ``"instance.output"``.
    target : str
        ``"instance.input"``.
    elements : tuple
        Connection elements applied in order (see :mod:`orchestration.cosim.elements`).
    """

    source: str
    target: str
    elements: tuple = ()

    @property
    def edge(self) -> tuple[str, str, str, str]:
        src, out = self.source.split(".", 1)
        dst, inp = self.target.split(".", 1)
        return src, out, dst, inp

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


@dataclass(frozen=True)
class ReadOutputs:
    """Read ``outputs`` of ``instance`` into the frame: one ``fmi2GetReal`` per step."""

    instance: str
    outputs: tuple[str, ...]


@dataclass(frozen=True)
class SetInputs:
    """Set every connected input of ``instance`` from the frame, through the connection
    elements: one ``fmi2SetReal`` per step (nothing for an instance without inputs)."""

    instance: str


Operation = Union[ReadOutputs, SetInputs]
"""One step of a schedule."""


class Algorithm:
    """Base class of coupling algorithms.

    An algorithm turns the connection graph into a *schedule*: a list of operations
    (:class:`ReadOutputs`, :class:`SetInputs`) executed in order at every communication
    point. Implementers override :meth:`schedule`.
    """

    name: ClassVar[str] = "algorithm"

    def schedule(self, slaves: Sequence[Any], connections: Sequence[Connection],
                 needed: dict[str, list[str]]) -> list[Operation]:  # pragma: no cover
        """Operations for one communication point.

        Parameters
        ----------
        slaves : sequence
            The slaves, in declaration order.
        connections : sequence of Connection
        needed : dict
            Instance -> outputs that must be read (connected or recorded), in order.
        """
        raise NotImplementedError

    def start_schedule(self, slaves: Sequence[Any], connections: Sequence[Connection],
                       needed: dict[str, list[str]]) -> list[Operation] | None:
        """Operations run once at the start time, after initialization (default: none).

        For propagating consistent initial values through the connections before the
        first :meth:`schedule`, as established masters do at initialization.
        """
        return None


class GaussSeidel(Algorithm):
    """Sequential coupling in the topological order of direct feed-through."""

    name = "gauss-seidel"

    def order(self, slaves, connections) -> list[str]:
        """Instance names upstream first (raises ``AlgebraicLoopError`` on a loop)."""
        return gauss_seidel_order([s.name for s in slaves],
                                  {s.name: s.feedthrough for s in slaves},
                                  [c.edge for c in connections])

    def schedule(self, slaves, connections, needed):
        order = self.order(slaves, connections)
        position = {name: i for i, name in enumerate(order)}
        consumers: dict[tuple[str, str], set[str]] = {}
        for c in connections:
            src, out, dst, _ = c.edge
            consumers.setdefault((src, out), set()).add(dst)
        early: dict[str, list[str]] = {}
        late: dict[str, list[str]] = {}
        for s in slaves:
            for o in needed[s.name]:
                # An output without feed-through is read before any input is set only if
                # a slave at or before this one in the order consumes it; otherwise it is
                # read with the slave's other outputs, in one call (one evaluation).
                first = not s.feedthrough.get(o) and any(
                    position[d] <= position[s.name] for d in consumers.get((s.name, o), ()))
                (early if first else late).setdefault(s.name, []).append(o)
        ops: list[Operation] = [ReadOutputs(s.name, tuple(early[s.name])) for s in slaves if s.name in early]
        for name in order:
            ops.append(SetInputs(name))
            if name in late:
                ops.append(ReadOutputs(name, tuple(late[name])))
        return ops


class Jacobi(Algorithm):
    """Parallel coupling: all outputs of ``t_k`` are read, then all inputs are set."""

    name = "jacobi"

    def schedule(self, slaves, connections, needed):
        ops: list[Operation] = [ReadOutputs(s.name, tuple(needed[s.name]))
                                for s in slaves if needed[s.name]]
        ops += [SetInputs(s.name) for s in slaves]
        return ops

    def start_schedule(self, slaves, connections, needed):
        """One Gauss-Seidel pass at the start time: consistent initial inputs.

        Without it a controller's first output would come from the start values of its
        inputs (zeros) instead of the plant's initial state. With it the first point
        equals Gauss-Seidel, the one-step delay acts from the second point on, and the
        result matches libcosim's fixed-step algorithm (which propagates values during
        initialization). Skipped when direct feed-through forms a loop.
        """
        try:
            return GaussSeidel().schedule(slaves, connections, needed)
        except AlgebraicLoopError:
            return None


ALGORITHMS: dict[str, type] = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}
"""Registry: master name (as in ``[simulation] master``) -> algorithm class."""


def algorithm_class(kind) -> type:
    """Resolve a coupling algorithm by name or class."""
    if isinstance(kind, type):
        return kind
    try:
        return ALGORITHMS[kind]
    except (KeyError, TypeError):
        raise KeyError(f"unknown master {kind!r}; allowed: {', '.join(ALGORITHMS)}") from None


@dataclass
class CoSimulationState:
    """A saved state of the whole co-simulation (slaves, elements, counter, values)."""

    k: int
    slave_states: dict[str, Any]
    element_states: list[Any]
    frame: np.ndarray
    owner: "CoSimulation" = field(repr=False)

    def free(self) -> None:
        """Release the slaves' saved states (FMU memory)."""
        for name, state in self.slave_states.items():
            self.owner.slave(name).free_state(state)
        self.slave_states = {}


class CoSimulation:
    """Slaves, connections, an algorithm and the one master loop.

    Parameters
    ----------
    slaves : sequence
        Objects with the slave interface (module docstring), distinct ``name``.
    connections : sequence of Connection
        Each input is the target of at most one connection.
    start, stop, step : float
        Communication grid [s]: ``t_k = start + k*step`` for ``k = 0 .. N``, with
        ``N = round((stop - start) / step)``.
    algorithm : str, type or Algorithm, optional
        ``"gauss-seidel"`` (default) or ``"jacobi"``, or an instance / class.
    record : sequence of str, optional
        Columns to record, ``"instance.variable"``: outputs, or connected inputs (the
        value delivered by the connection). Default: every output of every slave and
        every connected input, without the variables a slave lists in its optional ``texts``.
        A String is held in the frame as a key (:func:`orchestration.cosim.fmi.string_key`) and
        recorded as its text (:attr:`string_columns`).
    output_interval : int, optional
        Record every n-th communication point (``k = 0, n, 2n, ...``); the final point
        ``t_N`` is always recorded. Default 1: every point.

    Notes
    -----
    Lifecycle guarantee: :meth:`initialize` (slaves initialized in declaration order,
    elements reset, buffers bound), then :meth:`advance` / :meth:`run`, then
    :meth:`close` (always; :meth:`run` called on a fresh object does all three).
    """

    def __init__(self, slaves: Sequence[Any], connections: Sequence[Connection], *,
                 start: float, stop: float, step: float, algorithm="gauss-seidel",
                 record: Sequence[str] | None = None, metadata: dict | None = None,
                 output_interval: int = 1):
        self.slaves = list(slaves)
        self._by_name = {s.name: s for s in self.slaves}
        if len(self._by_name) != len(self.slaves):
            raise ValueError("slave names must be distinct")
        self.connections = list(connections)
        self.start, self.stop, self.step = float(start), float(stop), float(step)
        if not self.step > 0 or not self.stop >= self.start:
            raise ValueError("need step > 0 and stop >= start")
        self.n_steps = int(round((self.stop - self.start) / self.step))
        if abs(self.start + self.n_steps * self.step - self.stop) > 1e-9 * max(1.0, abs(self.stop)):
            raise ValueError(f"(stop - start) = {self.stop - self.start!r} s is not a "
                             f"whole number of steps H = {self.step!r} s")
        if isinstance(algorithm, Algorithm):
            self.algorithm = algorithm
        else:
            self.algorithm = algorithm_class(algorithm)()
        self.metadata = dict(metadata or {})
        self._check_connections()
        connected = [c.target for c in self.connections]
        if record is None:
            texts = {f"{s.name}.{v}" for s in self.slaves for v in getattr(s, "texts", ())}
            record = [n for n in [f"{s.name}.{o}" for s in self.slaves for o in s.outputs] + connected
                      if n not in texts]
        self.record = list(dict.fromkeys(record))
        for name in self.record:
            inst, _, var = name.partition(".")
            s = self._by_name.get(inst)
            if s is None or (var not in s.outputs and name not in connected):
                raise ValueError(f"cannot record {name!r}: not an output nor a connected input")
        self.string_columns: dict[int, Callable[[float], str]] = {
            j: self._by_name[name.partition(".")[0]].string_text for j, name in enumerate(self.record)
            if name.partition(".")[2] in getattr(self._by_name[name.partition(".")[0]], "strings", ())}
        """Column of :attr:`record` -> the text of its frame keys, for the String variables
        (a slave lists them in its optional ``strings`` and decodes with ``string_text``)."""
        if isinstance(output_interval, bool) or not isinstance(output_interval, int) \
                or output_interval < 1:
            raise ValueError(f"output_interval must be a whole number >= 1, got {output_interval!r}")
        self.output_interval = output_interval
        self.k = 0
        self._initialized = self._built = False
        self._finished = False
        self._closed = False
        self._sink = None
        self._chunk_rows = 0
        self._base = self._fill = self._next_record = self.rows_sent = 0
        self.loop = "not initialized"
        """Which body of the master loop runs the steps (``"C step runner"``, with ``"; elements called
        in Python: <type> on <connection>, ..."`` when some elements have no C form, or
        ``"Python body: <why>"``)."""
        self.stop_flag = StopFlag()
        """Set ``stop_flag[0] = True`` (e.g. from a signal handler) to make :meth:`advance`
        return at the next communication point, never inside an FMU call."""

    def slave(self, name: str):
        """The slave called ``name``."""
        return self._by_name[name]

    def _check_connections(self) -> None:
        targets = set()
        for c in self.connections:
            src, out, dst, inp = c.edge
            if src not in self._by_name or out not in self._by_name[src].outputs:
                raise ValueError(f"connection {c}: no output {c.source!r}")
            if dst not in self._by_name or inp not in self._by_name[dst].inputs:
                raise ValueError(f"connection {c}: no input {c.target!r}")
            if c.target in targets:
                raise ValueError(f"input {c.target!r} is connected twice")
            targets.add(c.target)

    # -- set-up --------------------------------------------------------------------------

    def initialize(self) -> None:
        """Initialize the slaves, reset the elements, lay out buffers and the schedule."""
        if self._initialized:
            return
        for s in self.slaves:
            s.initialize(self.start, self.stop)
        self._initialized = True
        for c in self.connections:
            for element in c.elements:
                element.reset()
        if not self._built:  # built once: restart() keeps the schedule and the plan
            self._build()
            self._built = True
        try:
            for act in self._start_actions:
                act(self.start)
        except ElementError as exc:
            raise SimulationError("connection element", "__call__", self.start, str(exc)) from exc

    def _build(self) -> None:
        recorded = set(self.record)
        needed: dict[str, list[str]] = {}
        for s in self.slaves:
            wanted = {c.edge[1] for c in self.connections if c.edge[0] == s.name}
            needed[s.name] = [o for o in s.outputs
                              if o in wanted or f"{s.name}.{o}" in recorded]
        ops = self.algorithm.schedule(self.slaves, self.connections, needed)
        self.schedule = ops
        columns, groups, inputs_of, input_offset = self._layout(ops)
        self.columns = columns
        index = {name: j for j, name in enumerate(columns)}
        self._frame = frame = np.zeros(max(1, len(columns)))
        view = (ctypes.c_double * len(frame)).from_buffer(frame)
        self._view = view

        def block(offset: int, n: int):
            return (ctypes.c_double * n).from_buffer(frame, offset * 8)

        readers = {}
        for name, outs, offset in groups:
            readers[(name, outs)] = self._by_name[name].bind_outputs(
                outs, block(offset, len(outs)))
        setters = {}
        writes = {}
        for s in self.slaves:
            conns = inputs_of[s.name]
            if not conns:
                continue
            names = [c.edge[3] for c in conns]
            write = s.bind_inputs(names, block(input_offset[s.name], len(conns)))
            plain = [(index[c.source], index[c.target]) for c in conns if not c.elements]
            shaped = [(index[c.source], index[c.target], tuple(c.elements))
                      for c in conns if c.elements]
            setters[s.name] = _make_setter(frame, view, plain, shaped, write)
            writes[s.name] = ("write", s, names, input_offset[s.name], plain, shaped)

        def action(op, reader_of):
            return reader_of(op.instance, op.outputs) if isinstance(op, ReadOutputs) else setters.get(op.instance)

        def scattered_reader(name, outs):
            # a read group of another layout: read into its own buffer, copy into the frame
            outs = tuple(outs)
            if (name, outs) in readers:
                return readers[(name, outs)]
            values = np.zeros(len(outs))
            read = self._by_name[name].bind_outputs(
                outs, (ctypes.c_double * len(outs)).from_buffer(values))
            columns = np.array([index[f"{name}.{o}"] for o in outs], dtype=np.intp)

            def read_into_frame(t: float) -> None:
                read(t)
                frame[columns] = values

            return read_into_frame

        actions = [a for a in (action(op, lambda n, o: readers[(n, tuple(o))]) for op in ops) if a]
        start_ops = self.algorithm.start_schedule(self.slaves, self.connections, needed)
        self._start_actions = [a for a in (action(op, scattered_reader) for op in start_ops or ()) if a]
        self._actions = actions
        self._steppers = [s.do_step for s in self.slaves]
        self._elements = [e for c in self.connections for e in c.elements]
        self._record_index = np.array([index[name] for name in self.record], dtype=np.intp)
        self._allocate_rows(len(self._record_index))  # a row holds the recorded columns only
        offsets = {(name, outs): offset for name, outs, offset in groups}
        program = [("read", self._by_name[op.instance], op.outputs, offsets[(op.instance, op.outputs)])
                   if isinstance(op, ReadOutputs) else writes.get(op.instance) for op in ops]
        self._native = self._native_steps([p for p in program if p is not None])

    def _layout(self, ops):
        """The frame: one contiguous block per read group, then one per slave's inputs.

        Returns ``(columns, groups, inputs_of, input_offset)``: the column names, the read
        groups ``(instance, outputs, offset)``, each slave's incoming connections and the
        offset of its input block.
        """
        columns: list[str] = []
        groups: list[tuple[str, tuple[str, ...], int]] = []
        for op in ops:
            if isinstance(op, ReadOutputs):
                groups.append((op.instance, op.outputs, len(columns)))
                columns += [f"{op.instance}.{o}" for o in op.outputs]
        inputs_of: dict[str, list[Connection]] = {s.name: [] for s in self.slaves}
        for c in self.connections:
            inputs_of[c.edge[2]].append(c)
        input_offset: dict[str, int] = {}
        for s in self.slaves:
            input_offset[s.name] = len(columns)
            columns += [c.target for c in inputs_of[s.name]]
        return columns, groups, inputs_of, input_offset

    def _native_steps(self, program) -> NativeSteps | None:
        """The plan for the step runner in C, if every slave is an FMU and it is available;
        :attr:`loop` says which body runs, and why."""
        self.loop = "Python body: not every slave is an FMI 2.0 FMU"
        if not all(getattr(s, "native_call", None) for s in self.slaves):
            return None
        self.loop = "Python body: variables other than Real are connected or recorded"
        if not all(entry[1].real_only(entry[2]) for entry in program):
            return None
        self.loop = "Python body: the FMU log tracks each step's time"
        steppers = [s.native_do_step() for s in self.slaves]
        if None in steppers:
            return None
        lib = native_library()
        if lib is None:
            self.loop = f"Python body: {unavailable_reason()}"
            return None
        native = NativeSteps(lib, program, steppers, self._frame, self._data, start=self.start,
                             step=self.step, every_row=self.output_interval, stop=self.stop_flag.value,
                             record=self._record_index)
        self.loop = "C step runner" + (f"; elements called in Python: {', '.join(native.python_elements)}"
                                       if native.python_elements else "")
        return native

    def _allocate_rows(self, width: int) -> None:
        """The recording buffer: every row of the run, or one chunk of them when streaming."""
        every = self.output_interval
        self.n_rows = self.n_steps // every + 1 + (1 if self.n_steps % every else 0)
        rows = self.n_rows if self._sink is None else min(self.n_rows, self._chunk_rows)
        self._data = np.zeros((rows, width))
        self._base = 0       # row index of _data[0]
        self._fill = 0       # rows filled in _data
        self._next_record = 0  # the next k to record

    # -- streaming ---------------------------------------------------------------------

    def stream_to(self, sink, chunk_rows: int = 4096) -> None:
        """Send the recorded rows to ``sink`` in chunks instead of keeping them all.

        Call before :meth:`initialize`. Memory then holds at most ``chunk_rows`` rows,
        whatever the run length.

        Parameters
        ----------
        sink : callable
            ``sink(time, values)``: ``time`` [s] of shape (n,), ``values`` of shape
            (n, len(record)), in the order of :attr:`record`. Called with consecutive
            rows; every value is finite (see :meth:`flush`).
        chunk_rows : int
            Rows kept in memory between two calls.
        """
        if self._initialized:
            raise RuntimeError("stream_to() must be called before initialize()")
        self._sink = sink
        self._chunk_rows = max(1, int(chunk_rows))

    def _row_k(self, rows: np.ndarray) -> np.ndarray:
        """Step index ``k`` of absolute row numbers (the last row may be the final point)."""
        k = rows * self.output_interval
        return np.minimum(k, self.n_steps)

    def flush(self) -> int:
        """Hand the rows in memory to the sink; return the number of rows sent.

        Raises
        ------
        DivergenceError
            If a recorded value is not finite: the rows before it are sent first.
        """
        n = self._fill
        if self._sink is None or n == 0:
            return 0
        values = self._data[:n].copy()  # the buffer is written again after this
        ks = self._row_k(np.arange(self._base, self._base + n))
        if self._finished:
            ks[-1] = self.k
        time = self.start + ks * self.step
        finite = np.isfinite(values)
        good = n
        if not finite.all():
            good = int(np.argmin(finite.all(axis=1)))
        if good:
            self._sink(time[:good], values[:good])
        self._base += n
        self._fill = 0
        if good < n:
            bad = int(np.argmin(finite[good]))
            self.rows_sent = self._base - n + good
            raise DivergenceError(self.record[bad].partition(".")[0], "record", float(time[good]),
                                  f"{self.record[bad]} = {values[good, bad]!r}",
                                  variable=self.record[bad], value=float(values[good, bad]))
        self.rows_sent = self._base
        return n

    @property
    def rows_recorded(self) -> int:
        """Rows recorded so far (sent to the sink or in memory)."""
        return self._base + self._fill

    # -- the master loop -----------------------------------------------------------------

    def advance(self, k_end: int | None = None, progress: Progress | None = None) -> None:
        """Run communication points ``k .. k_end - 1`` (schedule, record, doStep).

        An FMU that asks to end the simulation in step ``k`` (:class:`TerminationRequest`)
        ends it at ``t_(k+1)``: :attr:`terminated` says so, and later calls do nothing (the
        caller records that point with ``finish(partial=True)``).

        Parameters
        ----------
        k_end : int, optional
            Stop before this step index (default ``N``: up to ``stop``).
        progress : callable, optional
            ``progress(k, N)``, called about a hundred times per run.
        """
        self.initialize()
        if self.terminated is not None:  # an FMU ended the simulation
            return
        n = self.n_steps
        k_end = n if k_end is None else min(int(k_end), n)
        start, h = self.start, self.step
        actions, steppers = self._actions, self._steppers
        take, frame, data, record = np.take, self._frame, self._data, self._record_index
        capacity = len(self._data)
        every_row = self.output_interval
        stop_flag = self.stop_flag
        every = max(1, n // 100)
        next_report = (self.k // every + 1) * every if progress else k_end + 1
        k = self.k
        fill, record_k = self._fill, self._next_record
        t = start + k * h
        if self._native is not None:
            self._advance_native(k_end, progress, next_report, every)
            return
        stop_value = stop_flag.value
        try:
            while k < k_end:
                if stop_value.value:
                    break
                t = start + k * h
                for act in actions:
                    act(t)
                if k == record_k:
                    if fill == capacity:
                        self._fill, fill = fill, 0
                        self.flush()
                    take(frame, record, out=data[fill])  # row = the frame's recorded columns
                    fill += 1
                    self._fill = fill  # seen by an emergency stop while a doStep hangs
                    record_k += every_row
                for do_step in steppers:
                    do_step(t, h)
                k += 1
                if k >= next_report:
                    progress(k, n)
                    next_report += every
        except ElementError as exc:
            raise SimulationError("connection element", "__call__", t, str(exc)) from exc
        except TerminationRequest as request:
            k = self._end_by_request(request, k)
        finally:
            self.k = k
            self._fill, self._next_record = fill, record_k
        if progress is not None and k == n and next_report - every < n:
            progress(n, n)

    def _advance_native(self, k_end: int, progress: Progress | None, next_report: int, every: int) -> None:
        """:meth:`advance`'s body run by the step runner in C (:mod:`orchestration.cosim.native_steps`)."""
        n = self.n_steps
        plan = self._native.plan

        def flush_full(fill: int) -> None:
            self._fill = fill
            self.flush()

        report = (lambda k: progress(k, n)) if progress is not None else None
        try:
            self._native.run(self.k, k_end, self._fill, self._next_record, flush=flush_full,
                             progress=report, next_report=next_report, report_every=every)
        except ElementError as exc:
            raise SimulationError("connection element", "__call__", self.start + plan.k * self.step,
                                  str(exc)) from exc
        except TerminationRequest as request:
            plan.k = self._end_by_request(request, plan.k)
        finally:
            self.k, self._fill, self._next_record = plan.k, plan.fill, plan.record_k
        if progress is not None and self.k == n and plan.next_report - every < n:
            progress(n, n)

    terminated: str | None = None
    """``"terminated by INSTANCE at t = T s"`` once an FMU ended the simulation (else None):
    :meth:`advance` then stops at ``T``, the end of the step in which it asked."""

    def _end_by_request(self, request: TerminationRequest, k: int) -> int:
        """``request.instance`` asked to end the simulation in step ``k``: the slaves after it
        complete that step too (as all of them would have), and the run ends at ``t_(k+1)``
        (:attr:`terminated`, also in :attr:`metadata`, hence in ``metrics.json``); the next ``k``."""
        t, h = self.start + k * self.step, self.step
        if request.reached < t + h * (1 - 1e-9):  # NaN: the end of the step
            raise SimulationError(request.instance, "fmi2DoStep", t, f"asked to terminate the simulation at "
                                  f"t = {request.reached:.9g} s, inside the communication step to {t + h:.9g} s "
                                  "(a run ends on its grid)")
        after = [s.name for s in self.slaves].index(request.instance) + 1
        for slave in self.slaves[after:]:
            try:
                slave.do_step(t, h)
            except TerminationRequest:  # asks too: the first one's request ends the run
                pass
        end = self.start + (k + 1) * self.step
        self.terminated = f"terminated by {request.instance} at t = {end:.9g} s"
        self.metadata.update(terminated_by=request.instance, terminated_at=end)
        return k + 1

    def finish(self, partial: bool = False) -> None:
        """Evaluate and record the communication point ``t_k`` without stepping.

        Parameters
        ----------
        partial : bool
            False (default): the final point ``t_N = stop`` (requires ``k == N``). True:
            the current point of a run stopped early (an interrupt), recorded as its last
            row.
        """
        if not partial and self.k != self.n_steps:
            raise RuntimeError(f"finish() at step {self.k} of {self.n_steps}")
        t = self.start + self.k * self.step
        try:
            for act in self._actions:
                act(t)
        except ElementError as exc:
            raise SimulationError("connection element", "__call__", t, str(exc)) from exc
        if self._fill == len(self._data):
            self.flush()
        self._data[self._fill] = self._frame[self._record_index]
        self._fill += 1
        self._finished = True

    def result(self, rows: int | None = None, wall_time: float = 0.0,
               columns: Callable[[str], bool] | None = None) -> SimulationResult:
        """The recorded columns in memory (``rows`` first rows, default all reached); with
        ``columns``, only the recorded names it accepts (a study's case: the ones its metrics
        read, copied out of the buffer instead of all)."""
        if self._sink is not None and self._base:
            raise RuntimeError("result() of a streamed run: the rows went to the sink")
        rows = self._fill if rows is None else rows
        ks = self._row_k(np.arange(rows))
        if self._finished and rows and rows == self._fill:
            ks[rows - 1] = self.k
        time = self.start + ks * self.step
        kept = range(len(self.record)) if columns is None else [j for j, n in enumerate(self.record) if columns(n)]
        # np.take along the columns copies into C order at once (a[:, index] and a second copy
        # for C order took 3x as long)
        values = self._data[:rows].copy() if columns is None else np.take(self._data[:rows], kept, axis=1)
        at = {j: i for i, j in enumerate(kept)}
        strings = {self.record[j]: np.array([text(key) for key in values[:, at[j]]], dtype=object)
                   for j, text in self.string_columns.items() if j in at}
        return SimulationResult(time, tuple(self.record[j] for j in kept), values,
                                wall_time, dict(self.metadata), loop=self.loop, strings=strings)

    def first_nonfinite_row(self, rows: int | None = None) -> int | None:
        """The first of the ``rows`` rows in memory (default all) holding a recorded value that
        is not finite, None if every one is (a finite buffer, the usual case, in one pass)."""
        data = self._data[:self._fill if rows is None else rows]
        if np.isfinite(data).all():
            return None
        return int(np.argmin(np.isfinite(data).all(axis=1)))

    def run(self, progress: Progress | None = None,
            columns: Callable[[str], bool] | None = None) -> SimulationResult:
        """Initialize, simulate ``start .. stop``, terminate and close; return the result (of
        the recorded names ``columns`` accepts, default all: see :meth:`result`)."""
        tic = _time.perf_counter()
        try:
            self.initialize()
            self.advance(progress=progress)
            self.finish(partial=self.terminated is not None)
            self.terminate()
        finally:
            self.close()
        wall = _time.perf_counter() - tic
        return self.result(wall_time=wall, columns=columns)

    # -- state ---------------------------------------------------------------------------

    def save_state(self) -> CoSimulationState:
        """Save every slave's and element's state and the step counter."""
        self.initialize()
        return CoSimulationState(
            k=self.k,
            slave_states={s.name: s.get_state() for s in self.slaves},
            element_states=[e.get_state() for e in self._elements],
            frame=self._frame.copy(),
            owner=self,
        )

    def restore_state(self, state: CoSimulationState) -> None:
        """Return to a state from :meth:`save_state` (later recorded rows are rerun)."""
        for s in self.slaves:
            s.set_state(state.slave_states[s.name])
        for e, es in zip(self._elements, state.element_states):
            e.set_state(es)
        self._frame[:] = state.frame
        self.set_position(state.k)

    def set_position(self, k: int) -> None:
        """Continue at step ``k``: rows of ``t_j``, ``j >= k``, are (re)recorded.

        In memory the rows from ``k`` on are dropped; with a sink (:meth:`stream_to`) the
        rows before ``k`` are taken as already sent (the sink resumes after them).
        """
        self.initialize()
        every = self.output_interval
        rows = -(-int(k) // every)
        if self._sink is None:
            self._base, self._fill = 0, rows
        else:
            self._base, self._fill = rows, 0
        self.rows_sent = self._base
        self._next_record = rows * every
        self.k = int(k)
        self._finished = False
        if self.terminated is not None:
            self.terminated = None
            for key in ("terminated_by", "terminated_at"):
                self.metadata.pop(key, None)

    def restart(self) -> None:
        """Make a finished (or failed) run ready to run again from ``start`` on the same slaves,
        elements and schedule: a study's next case, whose slave parameters the caller has set.

        The step counter, the recording, the frame and the metadata return to those of a new
        object; the schedule, the frame's layout and the step runner's plan are kept (building
        them costs more than a case's Python). :meth:`initialize` then initializes the slaves
        again (a reusable slave resets its instance) and resets the elements.
        """
        if self._initialized:
            self.set_position(0)  # also forgets an FMU's termination
        self._initialized = self._closed = False
        self._base = self._fill = self.rows_sent = 0
        self.stop_flag[0] = False
        if self._built:
            self._frame[:] = 0.0

    # -- tear-down -----------------------------------------------------------------------

    def terminate(self) -> None:
        """Terminate every slave (``fmi2Terminate``)."""
        for s in self.slaves:
            s.terminate()

    def close(self) -> None:
        """Free every slave (always safe to call, also after an error)."""
        if self._closed:
            return
        self._closed = True
        errors = []
        for s in self.slaves:
            try:
                s.close()
            except Exception as exc:  # pragma: no cover - best effort clean-up
                errors.append(exc)
        if errors:
            raise errors[0]

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _make_setter(frame: np.ndarray, view, plain: list[tuple[int, int]], shaped: list[tuple],
                 write):
    """One 'set inputs' action: transfer values (elements applied) then one write.

    Plain connections (no elements) are copied by one numpy fancy-index assignment;
    connections with elements go value by value through their chain.
    """
    src = np.array([i for i, _ in plain], dtype=np.intp)
    dst = np.array([j for _, j in plain], dtype=np.intp)
    if not shaped:

        def set_plain(t: float) -> None:
            frame[dst] = frame[src]
            write(t)

        return set_plain

    copy = bool(plain)

    def set_inputs(t: float) -> None:
        if copy:
            frame[dst] = frame[src]
        for i, j, chain in shaped:
            value = view[i]
            for element in chain:
                value = element(t, value)
            view[j] = value
        write(t)

    return set_inputs
