"""FMU ``DeadZone``: the input dead-zone of MODEL.md §2 as a stand-alone FMU.

For tools whose connections cannot transform a signal (adcosim's own master applies the
dead-zone on the connection). Inputs ``v1 v2``, outputs ``u1 u2`` with direct feed-through
(``u_i`` depends on ``v_i``). The numerics are :class:`fmu_src.deadzone.DeadZone`.
"""

from _adcosim_b6d37481312b8820.fmu_shell import AdcosimSlave
from _adcosim_b6d37481312b8820.fmu_src.deadzone import DeadZone as DeadZoneModel


class DeadZone(AdcosimSlave):
    """Per channel: u = k_r (v - b_r) for v >= b_r, 0 inside (b_l, b_r), k_l (v - b_l) below."""

    description = "Input dead-zone with linear or expression branches (Li, Chen, Fu, Sun); adcosim"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.real_input("v1", 0.0, "N.m", "commanded torque of joint 1 (controller output)")
        self.real_input("v2", 0.0, "N.m", "commanded torque of joint 2 (controller output)")
        self.real_output("u1", "N.m", "torque delivered to joint 1", depends_on=("v1",))
        self.real_output("u2", "N.m", "torque delivered to joint 2", depends_on=("v2",))
        d = DeadZoneModel().flat()
        for i in (1, 2):
            self.real_parameter(f"b{i}l", d[f"b{i}l"], "N.m", f"left break point of channel {i}, < 0")
            self.real_parameter(f"b{i}r", d[f"b{i}r"], "N.m", f"right break point of channel {i}, > 0")
            self.real_parameter(f"k{i}l", d[f"k{i}l"], "1", f"slope of the linear left branch of channel {i}, > 0")
            self.real_parameter(f"k{i}r", d[f"k{i}r"], "1", f"slope of the linear right branch of channel {i}, > 0")
        for i in (1, 2):
            for side, name in (("l", "left"), ("r", "right")):
                self.string_parameter(
                    f"g{i}{side}", d[f"g{i}{side}"],
                    f"nonlinear {name} branch of channel {i} as an expression of v with "
                    f"g{i}{side}(b{i}{side}) = 0; empty = linear [gap: expression form and check]")
        self._v = self.block(("v1", "v2"))
        self.deadzone = None

    def _build(self, p):
        self.deadzone = DeadZoneModel.from_flat(p).validate()

    def _outputs(self, t):
        v1, v2 = self._store[self._v]
        return self.deadzone(v1, v2)

    def _step(self, t, h):
        pass
