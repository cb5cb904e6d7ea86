"""SI units of the adcosim FMUs, as FMI 2.0 ``<UnitDefinitions>``.

Each unit is given by its exponents of the SI base units (plus ``rad``, which FMI 2.0 lists
as a base unit of its own), so a tool can check and convert connected variables.
pythonfmu's variables have no ``unit`` attribute: :class:`fmu_shell.AdcosimSlave` adds the
attribute and this section to the model description.
"""

from xml.etree.ElementTree import Element, SubElement

BASE_UNITS = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "s/rad": {"s": 1, "rad": -1},
}
"""Unit name -> exponents of the base units ``kg m s A K mol cd rad``."""

_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def unit_definitions(names):
    """The ``<UnitDefinitions>`` element for the given unit names (sorted, each once).

    Raises
    ------
    KeyError
        If a name is not in :data:`BASE_UNITS`.
    """
    element = Element("UnitDefinitions")
    for name in sorted(set(names)):
        exponents = BASE_UNITS[name]
        unit = SubElement(element, "Unit", {"name": name})
        SubElement(unit, "BaseUnit", {b: str(exponents[b]) for b in _BASE_ORDER if b in exponents})
    return element
