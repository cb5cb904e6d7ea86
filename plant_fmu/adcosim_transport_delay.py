"""FMU ``TransportDelay``: time-varying transport delays on four channels.

For tools whose connections cannot delay a signal (adcosim's own master puts the delay on the
connection). Inputs ``u1 .. u4``, outputs ``y1 .. y4`` with direct feed-through (``y_i``
depends on ``u_i``: a zero delay passes the input through), ``y_i(t) = u_i(t − τ_i(t))`` at the
communication points. Parameters per channel: ``tau_i`` (an expression of ``t``, s),
``max_delay_i`` (s) and ``initial_i`` (the value before the start; empty: the first input).
The numerics are :class:`fmu_src.transport_delay.TransportDelayBank`, i.e. the delay
element's :class:`fmu_src.delay.DelayLine`.
"""

from fmu_shell import AdcosimSlave
from fmu_src.transport_delay import CHANNELS, TransportDelayBank, TransportDelayParams


class TransportDelay(AdcosimSlave):
    """Per channel: y_i(t_k) = u_i(t_k - tau_i(t_k)), linear interpolation, constant initial function."""

    description = "Time-varying transport delay on four channels (tau(t) expressions); adcosim"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        channels = range(1, CHANNELS + 1)
        for i in channels:
            self.real_input(f"u{i}", 0.0, None, f"signal of channel {i}, in any unit")
        for i in channels:
            self.real_output(f"y{i}", None, f"u{i} delayed by tau{i}(t), same unit", depends_on=(f"u{i}",))
        d = TransportDelayParams().flat()
        for i in channels:
            self.string_parameter(f"tau{i}", d[f"tau{i}"],
                                  f"delay of channel {i} in s, an expression of t in s (e.g. 0.2*(1.1 + sin(t)))")
            self.real_parameter(f"max_delay{i}", d[f"max_delay{i}"], "s",
                                f"upper bound of tau{i}, >= 0; sizes the history (tau{i}(t) above it is an error)")
            self.string_parameter(f"initial{i}", d[f"initial{i}"],
                                  f"value of channel {i} before the start, a number; empty = the first input value")
        self._u = self.block([f"u{i}" for i in channels])
        self.bank = None

    def _build(self, p):
        self.bank = TransportDelayBank(TransportDelayParams.from_flat(p).validate())

    def _outputs(self, t):
        return self.bank.outputs(t, self._store[self._u])

    def _step(self, t, h):
        self.bank.step(t, h, self._store[self._u])

    def _core_state(self):
        return self.bank.get_state()

    def _set_core_state(self, state):
        self.bank.set_state(state)
