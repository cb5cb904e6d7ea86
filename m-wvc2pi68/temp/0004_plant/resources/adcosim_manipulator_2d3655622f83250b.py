"""FMU ``Manipulator``: the 2-DOF manipulator with time-varying state delay (MODEL.md §1).

Inputs ``u1 u2`` (torques after the dead-zone) and, read only with
``delay_source = "external"``, the delayed states ``q1_del q2_del qd1_del qd2_del``.
Outputs ``q1 q2 qd1 qd2``, with no direct feed-through. The numerics are
:class:`fmu_src.plant.ManipulatorPlant`; this slave only registers variables and delegates.
"""

from _adcosim_2d3655622f83250b.fmu_shell.plant import PlantSlave
from _adcosim_2d3655622f83250b.fmu_src.plant import ManipulatorParams, ManipulatorPlant

_TAU = {
    1: "position delay tau1(t) = tau1_a + tau1_b*sin(tau1_omega*t + tau1_phi)",
    2: "rate delay tau2(t) = tau2_a + tau2_b*sin(tau2_omega*t + tau2_phi)",
}


class Manipulator(PlantSlave):
    """Delayed 2-DOF manipulator; RK4 with internal step H/ceil(H/max_step)."""

    description = ("2-DOF manipulator with time-varying state delay (Li, Chen, Fu, Sun), "
                   "RK4 with delay history; adcosim")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.real_input("u1", 0.0, "N.m", "joint 1 torque after the dead-zone")
        self.real_input("u2", 0.0, "N.m", "joint 2 torque after the dead-zone")
        self.real_input("q1_del", 0.0, "rad", "delayed angle q1(t - tau1(t)); read only if delay_source = external")
        self.real_input("q2_del", 0.0, "rad", "delayed angle q2(t - tau1(t)); read only if delay_source = external")
        self.real_input("qd1_del", 0.0, "rad/s", "delayed rate qd1(t - tau2(t)); read only if delay_source = external")
        self.real_input("qd2_del", 0.0, "rad/s", "delayed rate qd2(t - tau2(t)); read only if delay_source = external")
        self.real_output("q1", "rad", "joint 1 angle")
        self.real_output("q2", "rad", "joint 2 angle")
        self.real_output("qd1", "rad/s", "joint 1 rate")
        self.real_output("qd2", "rad/s", "joint 2 rate")
        d = ManipulatorParams().flat()
        self.real_parameter("m1", d["m1"], "kg", "mass of link 1, > 0")
        self.real_parameter("m2", d["m2"], "kg", "mass of link 2, > 0")
        self.real_parameter("l1", d["l1"], "m", "length of link 1, > 0")
        self.real_parameter("l2", d["l2"], "m", "length of link 2, > 0")
        self.real_parameter("g", d["g"], "m/s2", "gravitational acceleration, >= 0")
        self.real_parameter("q1_0", d["q1_0"], "rad", "initial joint 1 angle; also the history before the start [gap]")
        self.real_parameter("q2_0", d["q2_0"], "rad", "initial joint 2 angle; also the history before the start [gap]")
        self.real_parameter("qd1_0", d["qd1_0"], "rad/s", "initial joint 1 rate; also the history before the start [gap]")
        self.real_parameter("qd2_0", d["qd2_0"], "rad/s", "initial joint 2 rate; also the history before the start [gap]")
        for k, what in _TAU.items():
            self.real_parameter(f"tau{k}_a", d[f"tau{k}_a"], "s", f"mean of the {what} [gap: parametrization]")
            self.real_parameter(f"tau{k}_b", d[f"tau{k}_b"], "s", f"amplitude of the {what}; |b| <= a [gap]")
            self.real_parameter(f"tau{k}_omega", d[f"tau{k}_omega"], "rad/s",
                                f"angular frequency of the {what}; |b*omega| < 1 [gap]")
            self.real_parameter(f"tau{k}_phi", d[f"tau{k}_phi"], "rad", f"phase of the {what} [gap]")
        self.real_parameter("max_step", d["max_step"], "s",
                            "upper bound of the internal RK4 step, > 0 [gap: integration scheme]")
        self.string_parameter("dynamics_form", d["dynamics_form"],
                              "paper: qdd = B^-1 F + Bd^-1 (D + u); physical: qdd = B^-1 (F + D + u) [gap]")
        self.string_parameter("delay_source", d["delay_source"],
                              "internal: delayed states from the plant's own history; external: from "
                              "the inputs q1_del..qd2_del [gap]")
        self._u = self.block(("u1", "u2"))
        self._delayed = self.block(("q1_del", "q2_del", "qd1_del", "qd2_del"))
        self.plant = None

    def _make_plant(self, p):
        return ManipulatorPlant(ManipulatorParams.from_flat(p), t0=self.time)
