"""Overrides of connection elements' parameters: ``--set plant.u1.deadzone.b_r=0.6``.

A connection element is addressed by the connection's target input and the element's type,
then the parameter::

    plant.u1.deadzone.b_r=0.6                 # the dead-zone on the connection into plant.u1
    plant.q1_del.delay.tau="0.2+0.1*sin(t)"   # an expression: quote it
    plant.u1.delay[2].tau=0.05                # the second delay element on that connection

``TYPE[n]`` (counted from 1 among the elements of that type on the connection) is needed
only when a connection has several elements of one type. The parameter may be one the
element does not set yet (e.g. ``g_l`` of a dead-zone); the scenario's validation checks it
like a value written in the file. Any error names what exists: the connections that carry
elements, the element types on a connection, their count.
"""

from __future__ import annotations

import re

from ..errors import ScenarioError
from .schema import parse_value

__all__ = ["apply_element_override", "is_element_override"]

_ADDRESS = re.compile(r"^(?P<instance>[A-Za-z_]\w*)\.(?P<input>[A-Za-z_]\w*)\."
                      r"(?P<type>[A-Za-z_]\w*)(?:\[(?P<index>\d+)\])?\.(?P<param>[A-Za-z_]\w*)$")


def is_element_override(text: str) -> bool:
    """True if the key of ``text`` (``key=value``) has the element form (four parts)."""
    key = text.partition("=")[0].strip()
    return key.count(".") >= 3 or "[" in key


def apply_element_override(raw: dict, text: str) -> str | None:
    """Apply ``instance.input.type[.n].param=value`` to the raw scenario dict, in place.

    Parameters
    ----------
    raw : dict
        The scenario as read by :mod:`tomllib` (``raw["connection"]`` the connections).
    text : str
        The override, as given to ``--set``.

    Returns
    -------
    str or None
        The scenario key that was set (``connection[3].elements[1].b_r``), or None when
        ``text`` is not an element override (``instance.param=value``: not handled here).

    Raises
    ------
    ScenarioError
        A malformed address, no connection into that input, no element of that type on it,
        an ambiguous or out-of-range ``[n]``; the message lists what exists.
    """

    if not is_element_override(text):
        return None
    key, sep, value = text.partition("=")
    key = key.strip()
    match = _ADDRESS.match(key)
    if not sep or not match:
        raise ScenarioError("--set", text, "expected INSTANCE.INPUT.TYPE[.n].PARAM=VALUE for a connection "
                            "element, e.g. plant.u1.deadzone.b_r=0.6 or plant.u1.delay[2].tau=0.05")
    target = f"{match['instance']}.{match['input']}"
    connections = raw.get("connection", [])
    connections = connections if isinstance(connections, list) else []
    found = [(i, c) for i, c in enumerate(connections, start=1) if isinstance(c, dict) and c.get("to") == target]
    if not found:
        shaped = [f"{c.get('to')} ({', '.join(_types(c))})" for c in connections
                  if isinstance(c, dict) and _types(c)]
        raise ScenarioError("--set", text, f"no connection into {target}; connections with elements: "
                            f"{', '.join(shaped) or '(none)'}")
    i, conn = found[0]
    elements = conn.get("elements", [])
    elements = elements if isinstance(elements, list) else []
    kind = match["type"]
    of_kind = [j for j, e in enumerate(elements, start=1) if isinstance(e, dict) and e.get("type") == kind]
    if not of_kind:
        raise ScenarioError("--set", text, f"the connection into {target} (connection[{i}]) has no {kind!r} "
                            f"element; its elements: {', '.join(_types(conn)) or '(none)'}")
    if match["index"] is None:
        if len(of_kind) > 1:
            raise ScenarioError("--set", text, f"the connection into {target} has {len(of_kind)} {kind!r} "
                                f"elements; say which: {', '.join(f'{kind}[{n}]' for n in range(1, len(of_kind) + 1))}")
        n = 1
    else:
        n = int(match["index"])
        if not 1 <= n <= len(of_kind):
            raise ScenarioError("--set", text, f"the connection into {target} has {len(of_kind)} {kind!r} "
                                f"element(s): {', '.join(f'{kind}[{m}]' for m in range(1, len(of_kind) + 1))}")
    j = of_kind[n - 1]
    param = match["param"]
    if param == "type":
        raise ScenarioError("--set", text, "the element type cannot be overridden")
    elements[j - 1][param] = parse_value(value)
    return f"connection[{i}].elements[{j}].{param}"


def _types(conn: dict) -> list[str]:
    elements = conn.get("elements", [])
    if not isinstance(elements, list):
        return []
    return [str(e.get("type")) for e in elements if isinstance(e, dict)]
