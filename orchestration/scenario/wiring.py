"""Wiring by name, and the inputs a scenario leaves unconnected.

A connection whose ``from`` and ``to`` name instances only::

    [[connection]]
    from = "plant"
    to = "controller"

connects every output of ``plant`` to the input of ``controller`` with the same name
(``plant.y1 -> controller.y1``, ``plant.y1_d1 -> controller.y1_d1``, ...), in the order of
``plant``'s outputs. An input that a per-variable connection of the file connects keeps that
connection, wherever it stands in the file; elements (dead-zones, delays) go on per-variable
connections only. The loader (:func:`orchestration.scenario.load.load_document`) expands these
connections before checking them, so everything downstream — the master, ``scenario.toml``,
SSP export — sees the expanded connections.

An input that no connection feeds keeps its start value for the whole run. That is usually a
forgotten connection, so the loader warns about it (one line naming the inputs), unless the
component lists it under ``unconnected`` (names or ``fnmatch`` patterns, e.g.
``unconnected = ["*_del"]`` for a plant's delayed-state inputs when it delays internally).
Messages go to the ``adcosim.scenario`` logger: the warning at WARNING, what a by-name
connection connected at INFO (shown by ``--verbose``).
"""

from __future__ import annotations

import contextlib
import fnmatch
import logging
import sys
from typing import Any, Callable, Mapping, Sequence

__all__ = ["LOG", "is_by_name", "expand_by_name", "unconnected_inputs"]

LOG = logging.getLogger("adcosim.scenario")
"""The logger of scenario loading (what by-name connections connected; unconnected inputs)."""


class _Once(logging.Filter):
    """Pass each message once per process: a study loads its scenario once per case."""

    def __init__(self):
        super().__init__()
        self.seen: set[str] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if text in self.seen:
            return False
        self.seen.add(text)
        return True


ONCE = _Once()
LOG.addFilter(ONCE)


def is_by_name(conn: Mapping) -> bool:
    """Whether a ``[[connection]]`` table names instances only (``from = "plant"``)."""
    return all(isinstance(conn.get(k), str) and "." not in conn[k] for k in ("from", "to"))


def expand_by_name(raw: Sequence, outputs: Mapping[str, Mapping[str, Any]], inputs: Mapping[str, Mapping[str, Any]],
                   error: Callable[[str, str], Exception], source: str = "") -> list[tuple[str, dict]]:
    """The connections of a file with each by-name connection expanded.

    Parameters
    ----------
    raw : sequence of dict
        The ``[[connection]]`` tables, in order.
    outputs, inputs : mapping
        Instance -> its outputs / inputs (name -> model variable).
    error : callable
        ``error(key, problem)`` -> the exception to raise (names the file and the key).
    source : str
        The file, for the INFO message.

    Returns
    -------
    list of (key, table)
        ``(connection[i], table)`` per connection: a per-variable one as written, an expanded
        one as ``{"from": "a.x", "to": "b.x"}`` (its key still ``connection[i]``).
    """
    explicit = {conn["to"] for conn in raw if isinstance(conn, dict) and isinstance(conn.get("to"), str)
                and "." in conn["to"]}
    by_name: dict[str, int] = {}
    out: list[tuple[str, dict]] = []
    for i, conn in enumerate(raw, start=1):
        key = f"connection[{i}]"
        if not isinstance(conn, dict) or not is_by_name(conn):
            if isinstance(conn, dict) and any(isinstance(conn.get(k), str) and "." not in conn[k]
                                              for k in ("from", "to")):
                raise error(key, "'from' and 'to' name either two variables ('plant.y1', 'controller.y1') "
                            "or two instances ('plant', 'controller': every output to the input of that name)")
            out.append((key, conn))
            continue
        if conn.get("elements"):
            raise error(f"{key}.elements", "elements go on per-variable connections ('plant.y1' -> "
                        "'controller.y1'), not on a connection of two instances")
        extra = sorted(set(conn) - {"from", "to", "elements"})
        if extra:
            raise error(f"{key}.{extra[0]}", "unknown key; allowed: from, to, elements")
        a, b = conn["from"], conn["to"]
        for side, name, table in (("from", a, outputs), ("to", b, inputs)):
            if name not in table:
                raise error(f"{key}.{side}", f"unknown component {name!r}; components: {', '.join(table)}")
        pairs = [(f"{a}.{n}", f"{b}.{n}") for n in outputs[a] if n in inputs[b]]
        if not pairs:
            raise error(key, f"no output of {a} has the name of an input of {b}")
        made = []
        for src, dst in pairs:
            if dst in explicit:
                continue
            if dst in by_name:
                raise error(key, f"input {dst} is also offered by connection[{by_name[dst]}] (both by name); "
                            "connect it explicitly to choose")
            by_name[dst] = i
            out.append((key, {"from": src, "to": dst}))
            made.append(f"{src} -> {dst}")
        kept = len(pairs) - len(made)
        LOG.info("%s: %s (%s -> %s, by name) connected %d input(s)%s: %s", source, key, a, b, len(made),
                 f" ({kept} kept their explicit connection)" if kept else "", ", ".join(made) or "none")
    return out


def unconnected_inputs(inputs: Mapping[str, Mapping[str, Any]], connected: set[str],
                       meant: Mapping[str, Sequence[str]]) -> list[str]:
    """``instance.input`` of every input no connection feeds and no ``unconnected`` pattern
    of its component lists, in declaration order."""
    left = []
    for instance, names in inputs.items():
        patterns = meant.get(instance, ())
        for name in names:
            ref = f"{instance}.{name}"
            if ref not in connected and not any(fnmatch.fnmatchcase(name, p) for p in patterns):
                left.append(ref)
    return left


@contextlib.contextmanager
def messages_on_stderr(prefix: str, quiet: bool = False, verbose: bool = False):
    """Scenario loading's messages (:data:`LOG`) on stderr, after ``prefix``, one line each:
    warnings (unconnected inputs) unless ``--quiet``; with ``--verbose`` also what by-name
    connections connected."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_PrefixFormatter(prefix))
    level = logging.ERROR if quiet else logging.INFO if verbose else logging.WARNING
    old_level, old_propagate = LOG.level, LOG.propagate
    LOG.addHandler(handler)
    LOG.setLevel(level)
    LOG.propagate = False
    try:
        yield
    finally:
        LOG.removeHandler(handler)
        LOG.setLevel(old_level)
        LOG.propagate = old_propagate


class _PrefixFormatter:
    """``adcosim run: warning: <message>`` (``adcosim run: <message>`` below WARNING)."""

    def __init__(self, prefix: str):
        self.prefix = prefix

    def format(self, record) -> str:
        kind = "warning: " if record.levelno >= 30 else ""
        return f"{self.prefix}: {kind}{record.getMessage()}"
