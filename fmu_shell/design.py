"""Design constants and build-time start values of the shaped slaves (``adcosim build
--parameter`` and ``--set``).

A shaped slave class carries two class constants besides its shape: ``PARAMETERS``, the
design constants ((name, default) pairs), Real parameters that its expressions may use by
name (bound when the expressions are compiled at initialization), and ``STARTS``, start
values other than the defaults ((name, value) pairs), for any of its parameters.
"""


class ShapedConstants:
    """The class constants every shaped slave carries (the slave script sets them)."""

    M = 2
    """Channels m."""
    N = 2
    """Order n."""
    PARAMETERS = ()
    """Design constants: (name, default) pairs, Real parameters its expressions may use."""
    STARTS = ()
    """Start values other than the defaults: (name, value) pairs (see :func:`apply_starts`)."""


def register_constants(slave):
    """Register the slave's design constants (class constant ``PARAMETERS``, (name, default)
    pairs) as Real parameters, after its other variables (their value references follow)."""
    for name, value in slave.PARAMETERS:
        slave.real_parameter(name, value, None, "design constant, usable in this FMU's expressions "
                             "(read at initialization; set it without rebuilding)")


def apply_starts(slave):
    """Give the slave's parameters the start values of its class constant ``STARTS``
    ((name, value) pairs: ``adcosim build --set``); its model description shows them."""
    for name, value in slave.STARTS:
        vr = slave.vr_of(name)
        slave._store[vr] = float(value) if vr in slave._real_vrs else value
