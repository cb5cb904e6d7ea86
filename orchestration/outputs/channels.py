"""The channels of a scenario's loop: how many, what they are called, their units.

A controller (the component whose outputs include ``e1`` and ``v1``) serves m channels,
``e_i``/``v_i`` for i = 1..m. Each channel is named after the plant output that feeds the
controller's measured input ``y_i`` (shaped FMUs) or ``q_i`` (the arm): ``y1``, or the name your
own FMU gives it; the arm's FMUs declare their outputs as joints ("joint 1 angle"), so its
channels are ``joint1``, ``joint2``. Units are those the model descriptions declare, and none
where they declare none (the shaped FMUs: the signals are your plant's). Every output of the
project (metrics, summary, report, study tables, figures) takes its channels from here,
through :attr:`orchestration.scenario.schema.Scenario.channels`.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from typing import Any, Mapping, Sequence

from fmu_src.models import CONTROLLERS

__all__ = ["Channel", "ARM_CHANNELS", "find_channels", "channels_from_metadata", "unit_text"]

_JOINT = re.compile(r"joint (\d+)\b")


@dataclass(frozen=True)
class Channel:
    """One channel of the loop.

    Parameters
    ----------
    index : int
        i = 1..m: the controller's ``e_i``, ``v_i``, ``s_i``.
    name : str
        Key in metrics and study tables (``joint1``, ``y1``, ``channel1``).
    label : str
        Title in figures and reports (``joint 1``, ``channel 1 (plant.y1)``).
    measured : str
        The column ``instance.variable`` of the plant output fed back as ``y_i`` ("" if none).
    reference : str
        The column feeding the controller's ``yd_i`` ("" if none).
    e_unit, v_unit, s_unit, y_unit : str
        Declared units of ``e_i``, ``v_i``, ``s_i`` and the measured output; "" where none is
        declared.
    """

    index: int
    name: str
    label: str
    measured: str = ""
    reference: str = ""
    e_unit: str = ""
    v_unit: str = ""
    s_unit: str = ""
    y_unit: str = ""

    def unit(self, signal: str) -> str:
        """The declared unit of ``signal`` (``e``, ``v``, ``s``, ``y``; ``u`` as ``v``), "" for none."""
        return getattr(self, f"{'v' if signal == 'u' else signal}_unit", "")

    def as_dict(self) -> dict[str, Any]:
        """A JSON-able copy (results' metadata, worker processes)."""
        return asdict(self)


def _outputs(md) -> dict[str, Any]:
    return {v.name: v for v in md.modelVariables if v.causality == "output"}


def _inputs(md) -> dict[str, Any]:
    return {v.name: v for v in md.modelVariables if v.causality == "input"}


def controller_of(descriptions: Mapping[str, Any]) -> str | None:
    """The instance whose outputs include ``e1`` and ``v1`` (the first by name)."""
    found = sorted(n for n, md in descriptions.items() if {"e1", "v1"} <= set(_outputs(md)))
    return found[0] if found else None


def find_channels(descriptions: Mapping[str, Any], connections: Sequence) -> tuple[Channel, ...]:
    """The channels of a loop, from the model descriptions and the connections.

    Parameters
    ----------
    descriptions : mapping
        Instance -> fmpy model description.
    connections : sequence of ConnectionSpec
        ``source``/``target`` as ``instance.variable``.
    """
    controller = controller_of(descriptions)
    if controller is None:
        return ()
    outs, ins = _outputs(descriptions[controller]), _inputs(descriptions[controller])
    feeds = {c.target: c.source for c in connections}
    m = 0
    while f"e{m + 1}" in outs and f"v{m + 1}" in outs:
        m += 1
    channels, taken = [], set()
    for i in range(1, m + 1):
        measured = next((feeds[f"{controller}.{n}{i}"] for n in ("y", "q") if f"{controller}.{n}{i}" in feeds), "")
        source = _variable(descriptions, measured)
        joint = _JOINT.match(getattr(source, "description", None) or "") if source is not None else None
        if joint and joint[1] == str(i):
            name, label = f"joint{i}", f"joint {i}"
        elif measured:
            name, label = measured.partition(".")[2], f"channel {i} ({measured})"
        else:
            name, label = f"channel{i}", f"channel {i}"
        if name in taken or "." in name:
            name = f"channel{i}"
        taken.add(name)
        units = {f"{key}_unit": getattr(outs.get(f"{key}{i}"), "unit", None) or "" for key in ("e", "v", "s")}
        measured_input = source if source is not None else ins.get(f"y{i}") or ins.get(f"q{i}")
        units["y_unit"] = getattr(measured_input, "unit", None) or ""
        channels.append(Channel(i, name, label, measured, feeds.get(f"{controller}.yd{i}", ""), **units))
    return tuple(channels)


def _variable(descriptions, column: str):
    instance, _, name = column.partition(".")
    md = descriptions.get(instance)
    return _outputs(md).get(name) if md is not None else None


ARM_CONTROLLERS = tuple(m.identifier for m in CONTROLLERS.values())
"""Model identifiers of the arm's controllers (two joints): the catalog's controllers."""

ARM_CHANNELS = (Channel(1, "joint1", "joint 1", "plant.q1", "reference.yd1", "rad", "N.m", "rad/s", "rad"),
                Channel(2, "joint2", "joint 2", "plant.q2", "reference.yd2", "rad", "N.m", "rad/s", "rad"))
"""The channels of the built-in ``paper`` scenario as :func:`find_channels` finds them (a test
keeps the two equal): what a result or a table of the arm's controllers without channel facts
holds (results built by hand, study tables with ``joint<i>`` columns)."""


def channels_from_metadata(metadata: Mapping[str, Any], names: Sequence[str], controller: str | None
                           ) -> tuple[Channel, ...]:
    """The channels a result records: from its metadata (``channels``, set by every host); else,
    for one of the arm's controllers, :data:`ARM_CHANNELS`; else every ``e_i``/``v_i`` pair of
    ``controller`` among the column ``names``, as ``channel{i}`` without units."""
    given = metadata.get("channels")
    if given:
        return tuple(c if isinstance(c, Channel) else Channel(**c) for c in given)
    if controller is None:
        return ()
    columns, out, i = set(names), [], 1
    arm = metadata.get("components", {}).get(controller) in ARM_CONTROLLERS
    while f"{controller}.e{i}" in columns and f"{controller}.v{i}" in columns:
        out.append(ARM_CHANNELS[i - 1] if arm and i <= len(ARM_CHANNELS) else Channel(i, f"channel{i}", f"channel {i}"))
        i += 1
    return tuple(out)


def unit_text(unit: str, *, brackets: bool = False) -> str:
    """A unit as printed: ``N.m`` -> ``N·m``; "" stays "" (no unit declared, none printed).
    ``brackets``: `` [N·m]`` (with the leading space) for an axis label."""
    text = re.sub(r"(?<=\w)\.(?=\w)", "·", unit)
    return f" [{text}]" if brackets and text else text
