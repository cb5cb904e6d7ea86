"""Figures of adcosim: the paper's section 4, the loop's nonlinearities, sweeps and Monte Carlo.

The only module that imports matplotlib. It uses the object-oriented API
(:class:`matplotlib.figure.Figure`, rendered by the Agg canvas), so no GUI backend and no
global pyplot state are involved; every file is written atomically
(:func:`orchestration.outputs.results.atomic_write`). Colours, symbols, units and sizes come from :mod:`orchestration.reporting.style`.

Every drawing function takes the output path (its suffix is replaced by each format) and
``formats`` (a subset of :data:`~orchestration.reporting.style.FORMATS`) and returns the list of files
written, empty when the runs hold nothing to draw (e.g. PD has no adaptive weights).

Layouts, chosen for errors that differ by orders of magnitude between controllers:

- tracking errors and sliding variables: per channel, ``e_i(t)`` on a linear axis beside
  ``|e_i(t)|`` on a log axis, with the metrics' final window shaded;
- controller outputs: per channel, the start-up transient beside the rest of the run, each
  on its own scale;
- one row (or column) of panels per channel of the loop, any number m (one for m = 1),
  titled and labelled after the channel, with the units its model descriptions declare
  (:mod:`orchestration.outputs.channels`; the arm's: joint, rad, N·m);
- adaptive weights: A's scalar ``Ŵ_i`` and the neural controller's ``‖Ŵ_i‖`` in separate
  columns, each labelled;
- one legend per figure, outside the axes, below the panels.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np

from fmu_src.expressions import Expression
from fmu_src.models import CATALOG, CONTROLLERS, parameters_of, shaped_identifier

from . import style
from ..outputs import folder, progress
from ..cosim.model_description import core_parameters
from ..outputs.channels import ARM_CHANNELS, Channel, unit_text
from ..outputs.results import atomic_write, metrics_window

__all__ = [
    "FIGURES", "check_formats", "save_figure", "run_colors", "pretty_label",
    "plot_errors", "plot_controls", "plot_weights", "plot_sliding", "plot_tracking",
    "plot_overlay", "plot_run", "plot_run_figure", "warm_up", "plot_deadzone", "plot_delays", "loop_nonlinearities",
    "plot_sweep_metrics", "plot_mc_distribution", "plot_mc_against", "plot_mc_success",
]


# -- files ---------------------------------------------------------------------------------

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# matplotlib is imported by the functions that draw, on first use: importing this module (as
# the runner and the studies do) costs nothing to a command that does not plot (``run --no-plots``
# starts ~0.5 s faster; ``benchmarks/run_all.py``, row "whole process").


def check_formats(formats) -> tuple[str, ...]:
    """Validate figure formats: a subset of :data:`style.FORMATS`, duplicates dropped.

    Raises
    ------
    ValueError
        For an unknown format (the message names the allowed ones).
    """
    formats = tuple(dict.fromkeys(f.strip().lower().lstrip(".") for f in formats))
    unknown = [f for f in formats if f not in style.FORMATS]
    if unknown or not formats:
        raise ValueError(f"unknown figure format(s) {unknown}; allowed: {', '.join(style.FORMATS)}")
    return formats


def save_figure(fig: Figure, path, formats: Sequence[str] = style.DEFAULT_FORMATS) -> list[Path]:
    """Write ``fig`` as ``path`` with each format's suffix, atomically; return the files."""
    path = Path(path)
    folder.make_folders(path.parent)  # below a locked folder: never through a link
    written = []
    for fmt in check_formats(formats):
        target = path.with_suffix(f".{fmt}")

        def fill(stream, fmt=fmt) -> None:
            from matplotlib import rc_context

            with rc_context({"svg.hashsalt": "adcosim"}):  # SVG ids from a fixed salt: same figure, same file
                fig.savefig(stream, format=fmt, dpi=style.DPI, metadata=_metadata(fmt))

        written.append(atomic_write(target, fill))
    if written:
        progress.figure(written[0])  # one figure, in every format
    return written


def _max_n_locator(n: int):
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(n)


def _metadata(fmt: str) -> dict:
    # No creation date in SVG/PDF: the same run gives the same file.
    if fmt == "svg":
        return {"Date": None}
    if fmt == "pdf":
        return {"CreationDate": None}
    return {}


def _figure(rows: int, cols: int, *, width_ratios=None, height=None, sharex="col") -> tuple[Figure, np.ndarray]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(style.FIGURE_SIZE[0], height or style.FIGURE_SIZE[1]), layout="constrained")
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False,
                        gridspec_kw={"width_ratios": width_ratios} if width_ratios else None)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3, which="major")
        ax.tick_params(labelsize=style.FONT_SIZE)
    return fig, axes


def _legend(fig: Figure, axes, title: str = "") -> None:
    """One legend for the figure, below the panels (never on the data)."""
    handles, labels = {}, []
    for ax in np.ravel(axes):
        for h, label in zip(*ax.get_legend_handles_labels()):
            if label not in handles:
                handles[label] = h
                labels.append(label)
    if title:
        fig.suptitle(title, fontsize=style.FONT_SIZE + 2)
    if labels:
        longest = max(_visible_length(label) for label in labels)
        ncols = min(len(labels), 4 if longest <= 28 else 2 if longest <= 60 else 1)
        fig.legend([handles[label] for label in labels], labels, loc="outside lower center",
                   ncols=ncols, fontsize=style.LEGEND_FONT_SIZE, frameon=False)


def _visible_length(label: str) -> int:
    """Approximate number of characters a (mathtext) label shows: ``$\\lambda_1$`` counts 2."""
    return len(re.sub(r"[${}_^]", "", re.sub(r"\\[A-Za-z]+", "x", label)))


# -- runs, labels, colours -----------------------------------------------------------------

def _controller(result, controller: str | None = None) -> tuple[str | None, str | None]:
    """(controller instance, its model identifier) of a result."""
    instance = controller or result.controller_instance()
    model = result.metadata.get("components", {}).get(instance) if instance else None
    if model and model not in style.CONTROLLER_COLORS:  # a shaped controller takes its law's colour
        model = next((m for m in style.CONTROLLER_COLORS if model.startswith(f"{m}_m")), model)
    return instance, model


def _model_of(name: str | None) -> str | None:
    """A controller's model identifier from itself or from a ``--controller`` choice."""
    if name in style.CONTROLLER_COLORS:
        return name
    model = CONTROLLERS.get(name)
    return None if model is None else model.identifier


def run_colors(results: Mapping[str, object], controllers: Mapping[str, str] | None = None) -> dict[str, str]:
    """A colour per run label.

    Runs of different controllers take their controller's colour
    (:data:`style.CONTROLLER_COLORS`), so A is the same blue in every figure; several runs of
    one controller (a sweep) are told apart along :data:`style.SEQUENTIAL_COLORMAP`.
    """
    from matplotlib import colormaps

    models = {label: _controller(r, (controllers or {}).get(label))[1] for label, r in results.items()}
    count = {}
    for model in models.values():
        count[model] = count.get(model, 0) + 1
    colors, fallback = {}, iter(style.FALLBACK_COLORS * 10)
    shared = [label for label, m in models.items() if count[m] > 1]
    cmap = colormaps[style.SEQUENTIAL_COLORMAP]
    for k, label in enumerate(shared):
        colors[label] = _hex(cmap(0.85 * k / max(1, len(shared) - 1)))
    for label, model in models.items():
        if label not in colors:
            colors[label] = style.CONTROLLER_COLORS.get(model) or next(fallback)
    return colors


def _hex(rgba) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgba[:3])


_ASSIGNMENT = re.compile(r"(?:(?P<inst>[A-Za-z_]\w*)\.)?(?P<name>[A-Za-z_]\w*)\s*=\s*(?P<value>[^,]+)")


def pretty_label(label: str) -> str:
    """A legend label with the paper's symbols: ``lambda1=10, lambda2=5`` -> ``$\\lambda_1$ = 10, ...``.

    Parts that are not ``name=value`` assignments of a known parameter are kept as they are.
    """
    def one(match):
        symbol = style.PARAMETER_SYMBOLS.get(match["name"]) or shaped_symbol(match["name"])
        if symbol is None:
            return match[0]
        prefix = f"{match['inst']}." if match["inst"] and match["inst"] != "controller" else ""
        return f"{prefix}${symbol}$ = {match['value'].strip()}"

    return _ASSIGNMENT.sub(one, label)


def _indices(*groups) -> str:
    return ",".join(g for g in groups if g)


_SHAPED_SYMBOLS = (
    (re.compile(r"^lambda(\d+)_(\d+)$"), lambda i, k: rf"\lambda_{{{i},{k}}}"),
    (re.compile(r"^Omega(\d+)(?:_(\d+))?$"), lambda i, j: rf"\Omega_{{{_indices(i, j)}}}"),
    (re.compile(r"^W_hat(\d+)(?:_(\d+))?_0$"), lambda i, j: rf"\hat{{W}}_{{{_indices(i, j)}}}(0)"),
    (re.compile(r"^Kp(\d+)_(\d+)$"), lambda i, k: rf"K_{{p,{i}{k}}}"),
    (re.compile(r"^K1_(\d+)$"), lambda i: rf"K_{{1,{i}}}"),
    (re.compile(r"^beta(\d+)$"), lambda i: rf"\beta_{{{i}}}" if len(i) > 1 else rf"\beta_{i}"),
    (re.compile(r"^eps_Y$"), lambda: r"\varepsilon_\Upsilon"),
)
"""The shaped controllers' parameter names (any channel i, derivative k) -> mathtext."""


def shaped_symbol(name: str) -> str | None:
    r"""The paper's symbol of a shaped controller's parameter (``lambda2_1`` -> ``\lambda_{2,1}``),
    None for another name."""
    for pattern, symbol in _SHAPED_SYMBOLS:
        match = pattern.match(name)
        if match:
            return symbol(*match.groups())
    return None


def _series(results, controllers, variable: str):
    """(label, time, values, model) of every run holding ``<controller>.<variable>``."""
    for label, result in results.items():
        instance, model = _controller(result, (controllers or {}).get(label))
        if instance is None:
            continue
        name = f"{instance}.{variable}"
        if name in result:
            yield label, result.time, result[name], model


def _log_abs(values: np.ndarray) -> np.ndarray:
    return np.maximum(np.abs(values), style.LOG_FLOOR)


def _shade_final_window(ax, t_start: float, t_end: float) -> None:
    ax.axvspan(t_end - metrics_window(t_end - t_start), t_end, color="0.85", alpha=0.5, lw=0, zorder=0)


def _channels(results, controllers=None) -> tuple[Channel, ...]:
    """The channels of the runs: those of the run with the most channels (they share a loop)."""
    best: tuple[Channel, ...] = ()
    for label, result in results.items():
        instance, _ = _controller(result, (controllers or {}).get(label))
        if instance is not None:
            found = result.channels(instance)
            if len(found) > len(best):
                best = found
    return best


def _rows_height(m: int) -> float:
    """Figure height [in] for m rows of panels (the two-joint figure keeps its size)."""
    return style.FIGURE_SIZE[1] / 2 * max(m, 1) + (0.8 if m == 1 else 0.0)


def _axis_label(quantity, channel: Channel, key: str, *, absolute: bool = False) -> str:
    """Axis label of ``quantity`` on ``channel``, with the channel's declared unit of ``key``."""
    return quantity.label(channel.index, absolute=absolute, unit=unit_text(channel.unit(key)))


# -- the paper's figures -------------------------------------------------------------------

def _linear_and_log(results, path, formats, title, controllers, key: str, note: str) -> list[Path]:
    """Per channel: ``x_i(t)`` linear beside ``|x_i(t)|`` on a log axis."""
    quantity = style.QUANTITIES[key]
    colors = run_colors(results, controllers)
    channels = _channels(results, controllers)
    if not channels:
        return []
    fig, axes = _figure(len(channels), 2, height=_rows_height(len(channels)))
    drawn, t_start, t_end = False, math.inf, 0.0
    for row, channel in enumerate(channels):
        lin, log = axes[row]
        for label, t, x, _ in _series(results, controllers, f"{key}{channel.index}"):
            kw = dict(color=colors[label], lw=style.LINE_WIDTH, label=pretty_label(label))
            lin.plot(t, x, **kw)
            log.semilogy(t, _log_abs(x), **kw)
            drawn, t_start, t_end = True, min(t_start, float(t[0])), max(t_end, float(t[-1]))
        lin.set_ylabel(_axis_label(quantity, channel, key), fontsize=style.FONT_SIZE)
        log.set_ylabel(_axis_label(quantity, channel, key, absolute=True), fontsize=style.FONT_SIZE)
        lin.set_title(channel.label, fontsize=style.FONT_SIZE, loc="left")
    if not drawn:
        return []
    for channel, ax in zip(channels, axes[:, 1]):
        ax.set_title(f"{channel.label}, log scale{note.format(window=metrics_window(t_end - t_start)) if note else ''}",
                     fontsize=style.FONT_SIZE, loc="left")
        if note:
            _shade_final_window(ax, t_start, t_end)
    for ax in axes[-1]:
        ax.set_xlabel(style.TIME_LABEL, fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


def plot_errors(results, path, formats=style.DEFAULT_FORMATS, title="", controllers=None) -> list[Path]:
    """Tracking errors ``e_i = y_i - y_di``: linear beside log ``|e_i|`` (the metrics' window shaded)."""
    return _linear_and_log(results, path, formats, title, controllers, "e",
                           " (metrics' last {window:g} s shaded)")


def plot_sliding(results, path, formats=style.DEFAULT_FORMATS, title="", controllers=None) -> list[Path]:
    """Sliding variables ``s_i`` of the sliding-mode controllers (A, neural)."""
    return _linear_and_log(results, path, formats, title, controllers, "s", "")


def plot_controls(results, path, formats=style.DEFAULT_FORMATS, title="", controllers=None) -> list[Path]:
    """Controller outputs ``v_i``: the start-up transient beside the rest of the run."""
    quantity = style.QUANTITIES["v"]
    colors = run_colors(results, controllers)
    channels = _channels(results, controllers)
    if not channels:
        return []
    t_ends = [float(r.time[-1] - r.time[0]) for r in results.values()]
    window = min(style.STARTUP_WINDOW, 0.2 * min(t_ends)) if t_ends else style.STARTUP_WINDOW
    fig, axes = _figure(len(channels), 2, width_ratios=(1, 3), sharex="col", height=_rows_height(len(channels)))
    drawn = False
    for row, channel in enumerate(channels):
        start_ax, rest_ax = axes[row]
        for label, t, v, _ in _series(results, controllers, f"v{channel.index}"):
            early = t <= t[0] + window
            kw = dict(color=colors[label], lw=style.LINE_WIDTH, label=pretty_label(label))
            start_ax.plot(t[early], v[early], **kw)
            rest_ax.plot(t[~early], v[~early], **kw)
            drawn = True
        start_ax.set_ylabel(_axis_label(quantity, channel, "v"), fontsize=style.FONT_SIZE)
        # the narrow start-up panel's title names no channel (a shaped plant's "channel 1 (plant.y1)"
        # ran into its neighbour's); the wide panel's does
        start_ax.set_title(f"start-up, first {window:g} s", fontsize=style.FONT_SIZE, loc="left")
        rest_ax.set_title(f"{channel.label}: after start-up (own scale)", fontsize=style.FONT_SIZE, loc="left")
    if not drawn:
        return []
    for ax in axes[-1]:
        ax.set_xlabel(style.TIME_LABEL, fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


def _weight_series(results, controllers, i: int):
    """(label, time, values, model, component) of channel i's weights: ``W_hat{i}`` (one
    weight, or the neural norm) or ``W_hat{i}_{j}`` (a shaped controller's l_i weights)."""
    for label, t, w, model in _series(results, controllers, f"W_hat{i}"):
        yield label, t, w, model, None
    for label, result in results.items():
        instance, model = _controller(result, (controllers or {}).get(label))
        j = 1
        while instance is not None and f"{instance}.W_hat{i}_{j}" in result:
            yield label, result.time, result[f"{instance}.W_hat{i}_{j}"], model, j
            j += 1


def plot_weights(results, path, formats=style.DEFAULT_FORMATS, title="", controllers=None) -> list[Path]:
    """Adaptive weights: A's ``Ŵ_i`` (or its components ``Ŵ_i,j``) and the neural ``‖Ŵ_i‖`` in
    separate, labelled columns, a row per channel."""
    colors = run_colors(results, controllers)
    channels = _channels(results, controllers)
    kinds = []
    for channel in channels:
        for _, _, _, model, _ in _weight_series(results, controllers, channel.index):
            kind = style.WEIGHT_QUANTITY.get(model, "W_hat")
            if kind not in kinds:
                kinds.append(kind)
    if not kinds:
        return []
    fig, axes = _figure(len(channels), len(kinds), sharex=True, height=_rows_height(len(channels)))
    styles = ("-", "--", ":", "-.")
    for row, channel in enumerate(channels):
        for col, kind in enumerate(kinds):
            ax = axes[row, col]
            for label, t, w, model, j in _weight_series(results, controllers, channel.index):
                if style.WEIGHT_QUANTITY.get(model, "W_hat") == kind:
                    name = pretty_label(label) if j is None else f"{pretty_label(label)}, weight {j}"
                    ax.plot(t, w, color=colors[label], lw=style.LINE_WIDTH, label=name,
                            ls="-" if j is None else styles[(j - 1) % len(styles)])
            ax.set_ylabel(style.QUANTITIES[kind].label(channel.index), fontsize=style.FONT_SIZE)
            ax.set_title(channel.label, fontsize=style.FONT_SIZE, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel(style.TIME_LABEL, fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


def plot_tracking(result, path, formats=style.DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """Each channel's output ``y_i`` (the arm: ``q_i``) against its reference ``y_di``, a panel
    per channel."""
    channels = [c for c in _channels({"run": result}) if c.measured and c.measured in result]
    if not channels:
        return []
    _, model = _controller(result)
    color = style.CONTROLLER_COLORS.get(model, style.FALLBACK_COLORS[0])
    fig, axes = _figure(len(channels), 1, height=_rows_height(len(channels)))
    for row, channel in enumerate(channels):
        ax = axes[row, 0]
        arm = channel.name.startswith("joint")
        output = style.QUANTITIES["q"] if arm else style.QUANTITIES["y"]
        ax.plot(result.time, result[channel.measured], color=color, lw=style.LINE_WIDTH,
                label=f"{output.name} {output.symbol_of('i')}")
        if channel.reference in result:
            ax.plot(result.time, result[channel.reference], "--", color="0.2", lw=style.LINE_WIDTH,
                    label=f"reference {style.QUANTITIES['yd'].symbol_of('i')}")
        ax.set_ylabel(f"{channel.label}: {output.symbol_of(channel.index)}, "
                      f"{style.QUANTITIES['yd'].symbol_of(channel.index)}{unit_text(channel.y_unit, brackets=True)}",
                      fontsize=style.FONT_SIZE)
    axes[-1, 0].set_xlabel(style.TIME_LABEL, fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


FIGURES = {
    "tracking_error": plot_errors,
    "control": plot_controls,
    "weights": plot_weights,
    "sliding": plot_sliding,
}
"""Overlay figures of one or several runs: file stem -> drawing function."""


def plot_overlay(results: dict, figure: str, path, title: str = "", controllers: dict | None = None,
                 formats=style.DEFAULT_FORMATS) -> list[Path]:
    """One figure of :data:`FIGURES` with every run of ``results`` (label -> result) overlaid."""
    return FIGURES[figure](results, path, formats=formats, title=title, controllers=controllers)


def plot_run(result, out_dir, label: str = "", controller: str | None = None,
             formats=style.DEFAULT_FORMATS, loop: Mapping | None = None,
             figures: Sequence[str] = style.RUN_FIGURES) -> list[Path]:
    """Every figure of one run into ``out_dir`` (or those of ``figures`` only).

    Parameters
    ----------
    loop : mapping, optional
        :func:`loop_nonlinearities` of the run's scenario: adds ``deadzone`` and ``delays``.
    figures : sequence of str
        Which of :data:`style.RUN_FIGURES` to draw (all by default), always in that order:
        one figure per call lets worker processes share a run's figures
        (:func:`plot_run_figure`).
    """
    out_dir = Path(out_dir)
    name = label or "run"
    controllers = {name: controller} if controller else None
    written = []
    for figure in FIGURES:
        if figure in figures:
            written += plot_overlay({name: result}, figure, out_dir / figure, title=pretty_label(label),
                                    controllers=controllers, formats=formats)
    if "tracking" in figures:
        written += plot_tracking(result, out_dir / "tracking", formats, title=pretty_label(label))
    if loop:
        loop = {"deadzones": loop.get("deadzones", ()) if "deadzone" in figures else (),
                "delays": loop.get("delays", ()) if "delays" in figures else ()}
        written += plot_deadzone(result, loop.get("deadzones", ()), out_dir / "deadzone", formats,
                                 title=pretty_label(label))
        written += plot_delays(loop.get("delays", ()), result.time, out_dir / "delays", formats,
                               title=pretty_label(label))
    return written


def plot_run_figure(result, out_dir, figure: str, label: str = "", formats=style.DEFAULT_FORMATS,
                    scenario=None) -> list[Path]:
    """One figure of :func:`plot_run` (a stem of :data:`style.RUN_FIGURES`), from picklable
    arguments: the loop's nonlinearities are taken from ``scenario`` here (their delay
    functions cannot be sent to a worker process)."""
    loop = loop_nonlinearities(scenario) if scenario is not None and figure in ("deadzone", "delays") else None
    return plot_run(result, out_dir, label=label, formats=formats, loop=loop, figures=(figure,))


def warm_up() -> None:
    """Import matplotlib's figure and Agg canvas now (about 0.5 s), e.g. before forking
    drawing workers, which then inherit the imported modules."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401


# -- the loop's nonlinearities -------------------------------------------------------------

def loop_nonlinearities(scenario) -> dict:
    """The dead-zones and delays of a scenario's loop, as the run uses them.

    Returns
    -------
    dict
        ``deadzones``: list of ``(title, i, channel, v column, u column, unit)``: the loop's
        channel number i (None if unknown), ``channel`` a :class:`fmu_src.deadzone.DeadZoneChannel`
        (``u column`` None when the connection also transforms the signal otherwise, so u(v) is
        not pointwise), the declared unit of v_i ("" for none); ``delays``: list of
        ``(label, tau)``, ``tau`` a function of time [s] -> delay [s]: the plant's internal
        delays (the arm's τ₁, τ₂; a shaped plant's ``tau{k}``, ``delay_source = "internal"``)
        and every ``delay`` connection element.
    """
    deadzones, delays = [], []
    sim = scenario.simulation
    units = {c.index: c.v_unit for c in scenario.channels} or {c.index: c.v_unit for c in ARM_CHANNELS}
    for c in scenario.components:
        model, shaped = CATALOG.get(c.model_identifier), shaped_identifier(c.model_identifier)
        if model is not None and model.element == "deadzone":
            zone = parameters_of(model.identifier, core_parameters(c))
            for i, channel in enumerate(zone.channels, start=1):
                deadzones.append((f"{model.identifier} FMU {c.name}, channel {i}", i, channel,
                                  f"{c.name}.v{i}", f"{c.name}.u{i}", units.get(i, "")))
        elif model is not None and model.family == "plant":  # the arm: its internal delays
            values = core_parameters(c)
            if values.get("delay_source", "internal") == "internal":
                plant = parameters_of(model.identifier, values)
                for i, what, tau in ((1, "position", plant.tau1), (2, "rate", plant.tau2)):
                    delays.append((f"{style.QUANTITIES['tau'].symbol_of(i)}(t) = {tau.a:g} + {tau.b:g}·sin({tau.omega:g}t"
                                   f" {'+' if tau.phi >= 0 else '−'} {abs(tau.phi):.4g}), {what} delay in {c.name}", tau))
        elif shaped is not None and shaped[0] == "plant":
            values = core_parameters(c)
            k = 1
            while values.get("delay_source") != "external" and f"tau{k}" in values:
                text = values[f"tau{k}"]
                if isinstance(text, str) and text.strip() not in ("0", "0.0"):
                    expression = Expression(text, ("t",))
                    delays.append((f"{style.QUANTITIES['tau'].symbol_of(k)}(t) = {text}, delay of block {k} in "
                                   f"{c.name}", lambda t, at=expression.at: at((t,))))
                k += 1
    for conn in scenario.connections:
        number = re.search(r"(\d+)$", conn.source)
        i = int(number[1]) if number else None
        for e, element in zip(conn.elements, conn.build_elements(sim.start, sim.step)):
            if e.type == "deadzone":
                u_column = conn.target if len(conn.elements) == 1 else None
                deadzones.append((f"{conn.source} → {conn.target}", i, element.channel, conn.source, u_column,
                                  units.get(i, "")))
            elif e.type == "delay":
                tau = e.parameter_dict.get("tau")
                delays.append((f"τ(t) = {tau} on {conn.source} → {conn.target}", element.tau))
    return {"deadzones": deadzones, "delays": delays}


def plot_deadzone(result, deadzones: Iterable, path, formats=style.DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """The dead-zone ``u(v)`` of each channel, its breakpoints and slopes, and the visited (v, u).

    Per channel two panels: around the breakpoints (where the dead-zone acts) and over the
    whole range of ``v`` the run visited.
    """
    deadzones = list(deadzones)
    if not deadzones:
        return []
    _, model = _controller(result)
    color = style.CONTROLLER_COLORS.get(model, style.FALLBACK_COLORS[0])
    fig, axes = _figure(len(deadzones), 2, height=max(style.PANEL_HEIGHT * len(deadzones), 4.0), sharex=False)
    for row, (name, number, channel, v_col, u_col, unit) in enumerate(deadzones):
        i = number or "i"
        v_run = result[v_col] if v_col in result else np.zeros(0)
        u_run = result[u_col] if u_col and u_col in result else None
        width = 3.0 * max(abs(channel.b_l), abs(channel.b_r))
        lo = float(min(v_run.min(), -width)) if v_run.size else -width
        hi = float(max(v_run.max(), width)) if v_run.size else width
        for col, (a, b) in enumerate(((-width, width), (lo, hi))):
            ax = axes[row, col]
            grid = np.unique(np.concatenate((np.linspace(a, b, 801), [channel.b_l, channel.b_r])))
            ax.plot(grid, [channel(v) for v in grid], color="0.15", lw=1.0, zorder=2, label="dead-zone $u = D(v)$")
            if u_run is not None:
                inside = (v_run >= a) & (v_run <= b)
                ax.plot(v_run[inside], u_run[inside], "o", ms=3, mew=0, color=color, alpha=0.5, zorder=3,
                        label="$(v, u)$ visited by the run")
            for brk, side in ((channel.b_l, "l"), (channel.b_r, "r")):
                ax.axvline(brk, color="0.5", ls=":", lw=1)
            ax.set_xlim(a, b)
            ax.set_xlabel(style.QUANTITIES["v"].label(i, unit=unit_text(unit)), fontsize=style.FONT_SIZE)
            ax.set_ylabel(style.QUANTITIES["u" if unit == "N.m" else "u_in"].label(i, unit=unit_text(unit)),
                          fontsize=style.FONT_SIZE)  # N·m: a torque (the arm); else the plant's input
        zoom = axes[row, 0]
        left = f"$g_l$: {channel.g_l}" if channel.g_l.strip() else f"$k_l$ = {channel.k_l:g}"
        right = f"$g_r$: {channel.g_r}" if channel.g_r.strip() else f"$k_r$ = {channel.k_r:g}"
        zoom.text(0.02, 0.97, f"$b_l$ = {channel.b_l:g}, {left}\n$b_r$ = {channel.b_r:g}, {right}",
                  transform=zoom.transAxes, va="top", fontsize=style.LEGEND_FONT_SIZE,
                  bbox={"facecolor": "white", "edgecolor": "0.8", "alpha": 0.9})
        zoom.set_title(f"{name}: around the breakpoints", fontsize=style.FONT_SIZE, loc="left")
        axes[row, 1].set_title("range visited by the run", fontsize=style.FONT_SIZE, loc="left")
        axes[row, 1].xaxis.set_major_locator(_max_n_locator(7))
    _legend(fig, axes, f"Input dead-zones $u = D(v)$: {title}" if title else "Input dead-zones $u = D(v)$")
    return save_figure(fig, path, formats)


def plot_delays(delays: Iterable, time: np.ndarray, path, formats=style.DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """The delays ``τ(t)`` of the loop on the run's communication grid, as the run used them."""
    delays = list(delays)
    if not delays:
        return []
    fig, axes = _figure(1, 1, height=3.6)
    ax = axes[0, 0]
    for k, (label, tau) in enumerate(delays):
        ax.plot(time, [tau(float(t)) for t in time], lw=1.4, label=label,
                color=style.FALLBACK_COLORS[k % len(style.FALLBACK_COLORS)],
                ls=("-", "--", ":", "-.")[k % 4])  # equal delays on several connections stay visible
    ax.set_ylabel(r"delay $\tau(t)$ [s]", fontsize=style.FONT_SIZE)
    ax.set_xlabel(style.TIME_LABEL, fontsize=style.FONT_SIZE)
    ax.set_ylim(bottom=0)
    _legend(fig, axes, f"Delays of the loop: {title}" if title else "Delays of the loop")
    return save_figure(fig, path, formats)


# -- sweeps --------------------------------------------------------------------------------

def _metric_channels(names) -> tuple[Channel, ...]:
    """The channels a table of metrics names, in order (``joint1``, ``y3`` ...), from the
    channel facts of its runs where given (``channels``), else the arm's."""
    names = list(dict.fromkeys(names))
    known = {c.name: c for c in ARM_CHANNELS}
    return tuple(known.get(n) or Channel(k, n, n) for k, n in enumerate(names, start=1))


def plot_sweep_metrics(metrics: Mapping[str, Mapping], path, formats=style.DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """Per case of a sweep: max |e_i| over the final window and RMS e_i, a panel per channel,
    on a log axis.

    Parameters
    ----------
    metrics : mapping of label -> ``SimulationResult.metrics()`` dict
        In the sweep's order.
    """
    labels = [label for label, m in metrics.items() if m.get("channels")]
    if not labels:
        return []
    names = [n for label in labels for n in metrics[label]["channels"]]
    channels = _metric_channels(names)
    fig, axes = _figure(1, len(channels), height=3.8, sharex=True)
    x = np.arange(len(labels))
    for channel, ax in zip(channels, axes[0]):
        unit = next((m["channels"][channel.name].get("e_unit") for m in metrics.values()
                     if channel.name in m.get("channels", {})), None)
        windows = sorted({m["channels"][channel.name].get("window_s") for m in metrics.values()
                          if channel.name in m.get("channels", {})} - {None})
        window = f"{windows[0]:g} s" if len(windows) == 1 else "final window"
        for key, marker, color, name in (
                ("max_abs_e_last", "o", style.FALLBACK_COLORS[0], f"max |$e_i$| over the last {window}"),
                ("rms_e", "s", style.FALLBACK_COLORS[1], "RMS $e_i$ over the run")):
            y = [metrics[label]["channels"].get(channel.name, {}).get(key, math.nan) for label in labels]
            ax.semilogy(x, np.maximum(np.asarray(y, float), style.LOG_FLOOR), marker=marker, lw=1, color=color,
                        label=name)
        ax.set_xticks(x, [pretty_label(label).replace(", ", "\n") for label in labels], fontsize=style.LEGEND_FONT_SIZE)
        ax.set_ylabel(style.QUANTITIES["e"].label(channel.index, unit=None if unit is None else unit_text(unit)),
                      fontsize=style.FONT_SIZE)
        ax.set_title(channel.label, fontsize=style.FONT_SIZE, loc="left")
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


# -- Monte Carlo: figures of a table of per-run metrics ------------------------------------

def _rows(table) -> list[dict]:
    """Rows of a table given as a DataFrame, a mapping of columns or a sequence of row mappings."""
    if hasattr(table, "to_dict"):
        return table.to_dict("records")
    if isinstance(table, Mapping):
        keys = list(table)
        return [dict(zip(keys, values)) for values in zip(*(table[k] for k in keys))]
    return [dict(row) for row in table]


def _by_controller(rows) -> dict[str, list[dict]]:
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(str(row.get("controller", "")), []).append(row)
    return groups


def _controller_color(name: str, k: int) -> str:
    return style.CONTROLLER_COLORS.get(_model_of(name)) or style.FALLBACK_COLORS[k % len(style.FALLBACK_COLORS)]


def _finite(values) -> np.ndarray:
    a = np.asarray([float(v) if v not in (None, "") else math.nan for v in values], float)
    return a[np.isfinite(a)]


def _ok(row) -> bool:
    return str(row.get("status", "ok")) == "ok"


def _table_channels(rows, metric: str, channels) -> tuple[Channel, ...]:
    """The channels of a study table: ``channels`` if given, else those its columns
    ``<channel>.<metric>`` name."""
    if channels:
        return tuple(channels)
    suffix = f".{metric}"
    return _metric_channels(k[: -len(suffix)] for row in rows[:1] for k in row if k.endswith(suffix))


def _table_panels(table, metric: str, channels):
    """(rows by controller, channels, figure, axes) of a study table's figure with a panel per
    channel; None when the table names no channel."""
    rows = _rows(table)
    channels = _table_channels(rows, metric, channels)
    if not channels:
        return None
    fig, axes = _figure(1, len(channels), height=3.8, sharex=True)
    return _by_controller(rows), channels, fig, axes


def _table_figure(table, metric: str, channels, draw, path, formats, title: str) -> list[Path]:
    """One panel per channel, each drawn by ``draw(channel, ax, groups)`` (True when it drew
    something), saved with a legend; no file when no panel drew anything."""
    panels = _table_panels(table, metric, channels)
    if panels is None:
        return []
    groups, channels, fig, axes = panels
    drawn = False
    for channel, ax in zip(channels, axes[0]):
        drawn = draw(channel, ax, groups) or drawn
    if not drawn:
        return []
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


def plot_mc_distribution(table, path, formats=style.DEFAULT_FORMATS, metric: str = "max_abs_e_last",
                         title: str = "", channels=()) -> list[Path]:
    """Distribution of a metric per controller (box plot, log axis), one panel per channel.

    Parameters
    ----------
    table : DataFrame, mapping of columns, or sequence of rows
        One row per run with ``controller``, ``status`` (only ``ok`` rows are drawn) and
        ``<channel>.<metric>`` columns (``runs.csv``).
    channels : sequence of Channel, optional
        The loop's channels (names, units); default: from the columns.
    """
    def draw(channel, ax, groups):
        names, data = [], []
        for name, mine in groups.items():
            values = _finite(r.get(f"{channel.name}.{metric}") for r in mine if _ok(r))
            if values.size:
                names.append(name)
                data.append(np.maximum(values, style.LOG_FLOOR))
        if not data:
            return False
        box = ax.boxplot(data, patch_artist=True, widths=0.6)
        for k, (patch, name) in enumerate(zip(box["boxes"], names)):
            patch.set_facecolor(_controller_color(name, k))
            patch.set_alpha(0.6)
        for k, (name, values) in enumerate(zip(names, data), start=1):
            jitter = np.linspace(-0.15, 0.15, values.size) if values.size > 1 else np.zeros(1)
            ax.plot(k + jitter, values, ".", ms=3, color="0.2", alpha=0.5)
        ax.set_yscale("log")
        ax.set_xticks(range(1, len(names) + 1), names, fontsize=style.FONT_SIZE)
        ax.set_ylabel(_metric_label(metric, channel), fontsize=style.FONT_SIZE)
        ax.set_title(channel.label, fontsize=style.FONT_SIZE, loc="left")
        return True

    return _table_figure(table, metric, channels, draw, path, formats, title)


def _metric_label(metric: str, channel: Channel) -> str:
    i = channel.index
    e, v = unit_text(channel.e_unit, brackets=True), unit_text(channel.v_unit, brackets=True)
    rate = f" [{unit_text(channel.v_unit)}/s]" if channel.v_unit else ""
    labels = {
        "max_abs_e_last": f"max |$e_{{{i}}}$|, final window{e}",
        "rms_e": f"RMS $e_{{{i}}}${e}",
        "max_abs_v": f"max |$v_{{{i}}}$|{v}",
        "chattering": f"TV($v_{{{i}}}$)/T{rate}",
    }
    return labels.get(metric, f"{channel.label} {metric}")


def plot_mc_against(table, parameter: str, path, formats=style.DEFAULT_FORMATS, metric: str = "max_abs_e_last",
                    title: str = "", channels=()) -> list[Path]:
    """A metric against one varied parameter, per controller (log axis), one panel per channel.

    Failed runs are marked at the bottom of the axis with a cross at their parameter value.
    """
    def draw(channel, ax, groups):
        drawn = False
        for k, (name, mine) in enumerate(groups.items()):
            ok = [r for r in mine if _ok(r) and r.get(parameter) not in (None, "")]
            x = np.asarray([float(r[parameter]) for r in ok], float)
            y = np.asarray([float(r.get(f"{channel.name}.{metric}") or math.nan) for r in ok], float)
            keep = np.isfinite(x) & np.isfinite(y)
            if keep.any():
                ax.semilogy(x[keep], np.maximum(y[keep], style.LOG_FLOOR), "o", ms=3.5, alpha=0.7,
                            color=_controller_color(name, k), label=name)
                drawn = True
            failed = [float(r[parameter]) for r in mine if not _ok(r) and r.get(parameter) not in (None, "")]
            if failed:
                ax.plot(failed, np.full(len(failed), style.LOG_FLOOR), "x", color=_controller_color(name, k),
                        label=f"{name}: failed")
        ax.set_xlabel(pretty_label(f"{parameter}=").rstrip(" =") if "." not in parameter else parameter,
                      fontsize=style.FONT_SIZE)
        ax.set_ylabel(_metric_label(metric, channel), fontsize=style.FONT_SIZE)
        ax.set_title(channel.label, fontsize=style.FONT_SIZE, loc="left")
        return drawn

    return _table_figure(table, metric, channels, draw, path, formats, title)


def plot_mc_success(table, path, formats=style.DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """Success rate (share of runs with status ``ok``) per controller, with the counts."""
    groups = _by_controller(_rows(table))
    if not groups:
        return []
    fig, axes = _figure(1, 1, height=3.4)
    ax = axes[0, 0]
    names = list(groups)
    rates = [sum(_ok(r) for r in groups[n]) / len(groups[n]) for n in names]
    bars = ax.bar(range(len(names)), [100 * r for r in rates],
                  color=[_controller_color(n, k) for k, n in enumerate(names)], alpha=0.8)
    for bar, n in zip(bars, names):
        ok = sum(_ok(r) for r in groups[n])
        ax.annotate(f"{ok}/{len(groups[n])}", (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                    ha="center", va="bottom", fontsize=style.LEGEND_FONT_SIZE)
    ax.set_xticks(range(len(names)), names, fontsize=style.FONT_SIZE)
    ax.set_ylim(0, 110)
    ax.set_ylabel("runs that finished [%]", fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


# -- tuning (orchestration.studies.tune) ---------------------------------------------------------

_TUNE_METRICS = {"max_abs_e_last": "max |e| over the final window, worst channel", "rms_e": "RMS e, worst channel",
                 "max_abs_e": "max |e|, worst channel", "max_abs_v": "max |v|, worst channel",
                 "chattering": "TV(v)/T, worst channel"}


def plot_tune_history(numbers, values, feasible, path, formats=style.DEFAULT_FORMATS, metric: str = "",
                      title: str = "") -> list[Path]:
    """A tuning's objective per finished trial (log axis) and the best feasible value so far."""
    numbers, values, feasible = np.asarray(numbers), np.asarray(values, float), np.asarray(feasible, bool)
    fig, axes = _figure(1, 1, height=3.6)
    ax = axes[0, 0]
    shown = np.maximum(values, style.LOG_FLOOR)
    ax.semilogy(numbers[feasible], shown[feasible], "o", ms=3.5, alpha=0.6, color="#1f4e9c", label="trial")
    if (~feasible).any():
        ax.semilogy(numbers[~feasible], shown[~feasible], "x", ms=4, color="#7f7f7f", label="trial, constraint violated")
    best = np.minimum.accumulate(np.where(feasible, shown, np.inf))
    keep = np.isfinite(best)
    ax.step(numbers[keep], best[keep], where="post", color="#c0392b", lw=1.6, label="best so far")
    ax.set_xlabel("trial", fontsize=style.FONT_SIZE)
    ax.set_ylabel(_TUNE_METRICS.get(metric, metric), fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


def plot_tune_parameter(x, values, failed_x, path, formats=style.DEFAULT_FORMATS, parameter: str = "",
                        metric: str = "", log: bool = False, title: str = "") -> list[Path]:
    """A tuning's objective against one parameter (failed trials as crosses at the bottom)."""
    x, values = np.asarray(x, float), np.maximum(np.asarray(values, float), style.LOG_FLOOR)
    fig, axes = _figure(1, 1, height=3.6)
    ax = axes[0, 0]
    ax.semilogy(x, values, "o", ms=3.5, alpha=0.6, color="#1f4e9c", label="trial")
    if len(failed_x):
        ax.plot(failed_x, np.full(len(failed_x), values.min()), "x", color="#c0392b", label="failed or diverged trial")
    if log:
        ax.set_xscale("log")
    ax.set_xlabel(parameter, fontsize=style.FONT_SIZE)
    ax.set_ylabel(_TUNE_METRICS.get(metric, metric), fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)


def plot_tune_pareto(values, front, path, formats=style.DEFAULT_FORMATS, metrics=("", ""), title: str = "",
                     best: int | None = None) -> list[Path]:
    """Two objectives of every finished trial (log axes), the Pareto front joined, the trial
    ``best`` (an index into ``values``: the one chosen, ``best.toml``) starred."""
    values, front = np.maximum(np.asarray(values, float), style.LOG_FLOOR), np.asarray(front, bool)
    fig, axes = _figure(1, 1, height=4.0)
    ax = axes[0, 0]
    ax.loglog(values[~front, 0], values[~front, 1], "o", ms=3.5, alpha=0.4, color="#7f7f7f", label="trial")
    order = np.argsort(values[front, 0])
    ax.loglog(values[front, 0][order], values[front, 1][order], "o-", ms=4.5, color="#c0392b", label="Pareto front")
    if best is not None:
        ax.loglog(values[best, 0], values[best, 1], "*", ms=14, color="#1f4e9c", label="best (best.toml)")
    ax.set_xlabel(_TUNE_METRICS.get(metrics[0], metrics[0]), fontsize=style.FONT_SIZE)
    ax.set_ylabel(_TUNE_METRICS.get(metrics[1], metrics[1]), fontsize=style.FONT_SIZE)
    _legend(fig, axes, title)
    return save_figure(fig, path, formats)
