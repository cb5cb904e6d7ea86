"""The plotting style of adcosim: colours, symbols, units and sizes, as plain data.

This module holds facts only and imports no plotting library; :mod:`orchestration.reporting.plots`
(the one module that imports matplotlib) applies them. Every figure takes a controller's
colour, a quantity's symbol and unit, and the figure sizes from here, so a controller keeps
its colour and a quantity its label in every figure of every command.

Symbols are matplotlib mathtext, written as in the paper (``e_1``, ``v_1``, ``\\hat W_1``,
``\\lambda_1``); ``{i}`` stands for the channel number (the arm: the joint).
"""

from __future__ import annotations

from dataclasses import dataclass

from fmu_src.models import MODELS

__all__ = [
    "CONTROLLER_COLORS", "CONTROLLER_SHORT", "FALLBACK_COLORS", "SEQUENTIAL_COLORMAP",
    "Quantity", "QUANTITIES", "WEIGHT_QUANTITY", "PARAMETER_SYMBOLS", "TIME_LABEL",
    "FIGURE_SIZE", "PANEL_HEIGHT", "DPI", "LINE_WIDTH", "FONT_SIZE", "LEGEND_FONT_SIZE",
    "STARTUP_WINDOW", "STEADY_WINDOW", "LOG_FLOOR", "FORMATS",
    "DEFAULT_FORMATS", "RUN_FIGURES",
]

CONTROLLER_COLORS = {m.identifier: m.color for m in MODELS if m.color}
"""Model identifier of a controller FMU -> its colour, in every figure (from the catalog: blue
for the paper's controller A, red for PD, orange for the adaptive neural baseline)."""

CONTROLLER_SHORT = {m.identifier: m.short for m in MODELS if m.short}
"""Model identifier -> short name used in figure annotations and the report's claims."""

FALLBACK_COLORS = ("#4d4d4d", "#7b3294", "#008837", "#a6611a", "#0571b0", "#ca0020")
"""Colours of runs whose controller has no colour of its own (other FMUs), in order."""

SEQUENTIAL_COLORMAP = "viridis"
"""Colour map of the runs of one controller in a sweep (ordered cases), sampled in [0, 0.85]."""


@dataclass(frozen=True)
class Quantity:
    """A plotted quantity: what it is, its symbol (mathtext, ``{i}`` = joint) and its unit."""

    name: str
    symbol: str
    unit: str = ""

    def label(self, i: int | str = "i", *, absolute: bool = False, unit: str | None = None) -> str:
        """Axis label such as ``tracking error $e_{1}$ [rad]`` (``|e_1|`` with ``absolute``);
        ``unit`` replaces :attr:`unit` (a channel's declared unit; "" for none)."""
        symbol = self.symbol.format(i=i)
        symbol = f"|{symbol}|" if absolute else symbol
        unit = self.unit if unit is None else unit
        unit = f" [{unit}]" if unit else ""
        return f"{self.name} ${symbol}${unit}"

    def symbol_of(self, i: int | str = "i") -> str:
        """The symbol alone, in dollars: ``$e_{1}$``."""
        return f"${self.symbol.format(i=i)}$"


QUANTITIES = {
    "e": Quantity("tracking error", "e_{{{i}}}", "rad"),
    "v": Quantity("controller output", "v_{{{i}}}", "N·m"),
    "u": Quantity("plant torque", "u_{{{i}}}", "N·m"),
    "u_in": Quantity("plant input", "u_{{{i}}}", ""),
    "s": Quantity("sliding variable", "s_{{{i}}}", "rad/s"),
    "W_hat": Quantity("adaptive weight", r"\hat{{W}}_{{{i}}}", ""),
    "W_hat_norm": Quantity("network weight norm", r"\Vert\hat{{W}}_{{{i}}}\Vert", ""),
    "q": Quantity("joint angle", "q_{{{i}}}", "rad"),
    "y": Quantity("output", "y_{{{i}}}", ""),
    "yd": Quantity("reference", "y_{{d{i}}}", "rad"),
    "tau": Quantity("delay", r"\tau_{{{i}}}", "s"),
}
"""Quantity key -> :class:`Quantity`. The key is the variable name without the joint number."""

WEIGHT_QUANTITY = {m.identifier: m.weight for m in MODELS if m.weight}
"""What a controller's output ``W_hat{i}`` is: A's scalar estimate Ŵ_i, or the norm ‖Ŵ_i‖
of the neural controller's weight matrix. Different quantities: never on one axis."""

PARAMETER_SYMBOLS = {
    "lambda1": r"\lambda_1", "lambda2": r"\lambda_2",
    "gamma1": r"\gamma_1", "gamma2": r"\gamma_2",
    "Omega1": r"\Omega_1", "Omega2": r"\Omega_2",
    "K1_1": r"K_{1,1}", "K1_2": r"K_{1,2}",
    "beta1": r"\beta_1", "beta2": r"\beta_2",
    "alpha": r"\alpha", "eps_s": r"\varepsilon_s", "tau_bar": r"\bar\tau",
    "Kp1": r"K_{p1}", "Kp2": r"K_{p2}", "Kd1": r"K_{d1}", "Kd2": r"K_{d2}",
    "m1": "m_1", "m2": "m_2", "l1": "l_1", "l2": "l_2", "g": "g",
    "tau1_a": r"a_{\tau_1}", "tau1_b": r"b_{\tau_1}", "tau2_a": r"a_{\tau_2}", "tau2_b": r"b_{\tau_2}",
    "b1l": r"b_{1l}", "b1r": r"b_{1r}", "k1l": r"k_{1l}", "k1r": r"k_{1r}",
    "b2l": r"b_{2l}", "b2r": r"b_{2r}", "k2l": r"k_{2l}", "k2r": r"k_{2r}",
    "b_l": r"b_l", "b_r": r"b_r", "k_l": r"k_l", "k_r": r"k_r",
    "step": "H", "stop": r"t_{end}",
}
"""Parameter name -> mathtext symbol for legends (``lambda1=10`` is drawn ``λ₁ = 10``)."""

TIME_LABEL = "time $t$ [s]"

FIGURE_SIZE = (9.0, 6.0)
"""Width and height [in] of a two-joint figure."""
PANEL_HEIGHT = 2.6
"""Height [in] of one row of panels in figures with a variable number of rows."""
DPI = 150
"""Resolution of raster formats [dots per inch]."""
LINE_WIDTH = 1.0
FONT_SIZE = 9
LEGEND_FONT_SIZE = 8

STARTUP_WINDOW = 0.5
"""Length [s] of the start-up panel of the controller outputs: the start-up spike (±1300 N·m
under controller A) is drawn there, the steady state beside it on its own scale."""
STEADY_WINDOW = 5.0
"""The final window [s] of the metrics (``max_abs_e_last``), shaded in the error figures."""
LOG_FLOOR = 1e-6
"""Smallest value [in the quantity's unit] shown on a log axis of |e| or |s| (zeros are clipped there)."""

FORMATS = ("png", "svg", "pdf")
"""Figure file formats the commands can write (``--format``)."""
DEFAULT_FORMATS = ("png",)
RUN_FIGURES = ("tracking_error", "control", "weights", "sliding", "tracking", "deadzone", "delays")
"""File stems of the figures :func:`orchestration.reporting.plots.plot_run` can write into a run's folder
(the overlays of ``plots.FIGURES``, then tracking, dead-zones and delays), each in any of
:data:`FORMATS`: the stale-file cleaner of :mod:`orchestration.studies.runner` removes exactly these."""
