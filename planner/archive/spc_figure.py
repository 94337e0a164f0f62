"""The control chart drawn: the figure (PNG/SVG, :func:`write_chart_figure`) and the page
(:func:`chart_page`).

The figure is two panels on an A4 page's width: the individuals (or X̄) chart with its centre line,
control limits, the 1σ and 2σ zone lines the run rules read, the specification limits where they fall
near the data, and every flagged point ringed in red with the numbers of the rules it completes; below
it the moving-range (or range) chart with its limits. The page (jinja2, ``templates/spc.html.j2``) puts
the verdict in one line at the top, then the figure as inline SVG, the signals, the capability table
with its 95 % intervals, the limits and the data. Nothing on it is fetched (no script, inline CSS); every
number it states comes from :func:`~planner.archive.spc_document.chart_document` through ``data-field``,
as the record page does, so a test can read both. Same chart → same bytes (fixed SVG salt, no dates).
"""

from __future__ import annotations

import math
from collections import defaultdict

from markupsafe import Markup, escape

from metrology.foundation.files import pyplot, save_figure
from planner.archive.spc_chart import ControlChart
from planner.archive.spc_document import chart_document
from planner.record.figures import scoped_ids, svg_of
from planner.record.page import lookup, page_environment

__all__ = ["chart_figure", "write_chart_figure", "chart_svg", "chart_page", "number_decimals"]

#: A4's printable width (inches) and the panels' height: read at 100 % on paper.
FIGURE_SIZE_IN = (7.0, 5.4)
#: At most this many points get their serial as a tick label; more are numbered.
MAX_SERIAL_TICKS = 30
#: Past the serial ticks, flagged points carry their serial when there are at most this many.
MAX_SERIALS_NAMED = 8
#: Specification limits further than this many control-limit half-widths from the centre are not
#: drawn to scale (they would squeeze the points into a line); their value is written at the edge.
SPEC_SCALE_LIMIT = 3.0
COLOURS = {
    "points": "#35618f",
    "centre": "#2e7d32",
    "limits": "#c62828",
    "zones": "#b0b0b0",
    "spec": "#e08600",
    "flag": "#d50000",
}


def serial_text(serial) -> str:
    """A serial as shown: a record filed without one is "—"."""
    return "—" if serial is None else str(serial)


def number_decimals(chart: ControlChart) -> int:
    """Decimals that show a plotted point's σ to 3 significant digits (0–9): how limits are printed."""
    sigma = abs(chart.point_sigma)
    return 4 if sigma == 0 or not math.isfinite(sigma) else min(9, max(0, 2 - math.floor(math.log10(sigma))))


def chart_figure(chart: ControlChart):
    """The chart as a matplotlib figure (Agg): the location panel over the dispersion panel."""
    plt = pyplot()
    with plt.rc_context({"font.size": 8.5, "axes.titlesize": 9.5}):
        figure, (top, bottom) = plt.subplots(
            2, 1, figsize=FIGURE_SIZE_IN, sharex=True, gridspec_kw={"height_ratios": [3.0, 1.5]}
        )
        decimals = number_decimals(chart)
        flags = _flags_by_chart(chart)
        _location_panel(top, chart, flags["location"], decimals)
        _dispersion_panel(bottom, chart, flags["dispersion"], decimals)
        _serial_ticks(bottom, chart)
        figure.suptitle(_title(chart), x=0.01, ha="left", fontsize=10, fontweight="bold")
        top.set_title(_subtitle(chart), loc="left", fontsize=8.5)
        bottom_margin = 0.17 if len(chart.points) <= MAX_SERIAL_TICKS else 0.1  # room for slanted serials
        figure.subplots_adjust(left=0.1, right=0.83, top=0.88, bottom=bottom_margin, hspace=0.12)
    return figure


def _title(chart: ControlChart) -> str:
    count = len(chart.values)
    size = chart.subgroup_size
    kind = "individuals and moving range" if chart.individuals else f"X̄–R, subgroups of {size}"
    return f"{chart.characteristic} ({chart.unit}) — {kind}, {count} values"


def _subtitle(chart: ControlChart) -> str:
    signals = len(chart.violations)
    state = "in control: no Western Electric rule fired" if not signals else f"{signals} signal(s) flagged"
    capability = chart.capability
    parts = [state]
    for name, value, interval in (
        ("Cp", capability.cp, capability.cp_ci95),
        ("Cpk", capability.cpk, capability.cpk_ci95),
    ):
        if value is not None:
            parts.append(f"{name} {value:.2f} [{interval[0]:.2f}, {interval[1]:.2f}]")
    if capability.cpk is not None:
        parts[-1] += " (95 %)"
    return "  ·  ".join(parts)


def _flags_by_chart(chart: ControlChart) -> dict[str, dict[int, list[int]]]:
    """For each panel, the rules that fired at each point index."""
    flags: dict[str, dict[int, list[int]]] = {"location": defaultdict(list), "dispersion": defaultdict(list)}
    for violation in chart.violations:
        flags[violation.chart][violation.index].append(violation.rule)
    return flags


def _positions(chart: ControlChart, dispersion: bool = False) -> list[int]:
    """1-based point numbers; the first moving range sits at the second value."""
    start = 2 if (dispersion and chart.individuals) else 1
    count = len(chart.dispersion) if dispersion else len(chart.points)
    return list(range(start, start + count))


def _location_panel(axes, chart: ControlChart, flags, decimals: int) -> None:
    x = _positions(chart)
    size = _marker_size(len(x))
    axes.plot(x, chart.points, "-o", color=COLOURS["points"], markersize=size, linewidth=0.9, zorder=3)
    sigma = chart.point_sigma
    for k in (-2, -1, 1, 2):
        axes.axhline(chart.centre_line + k * sigma, color=COLOURS["zones"], linewidth=0.6, linestyle=":")
    lines = [("UCL", chart.ucl, COLOURS["limits"], "--"), ("LCL", chart.lcl, COLOURS["limits"], "--")]
    lines.append(("x̄" if chart.individuals else "x̿", chart.centre_line, COLOURS["centre"], "-"))
    for label, value, colour, style in lines:
        axes.axhline(value, color=colour, linewidth=1.1, linestyle=style, zorder=2)
        _right_label(axes, value, f"{label} {value:.{decimals}f}", colour)
    if chart.individuals:
        _spec_lines(axes, chart, decimals)
    # Past the serial ticks, a few flagged points carry their serial (more would hide the chart).
    named = len(chart.points) > MAX_SERIAL_TICKS and len(flags) <= MAX_SERIALS_NAMED
    serials = [serial_text(chart.point_serial(i)) for i in flags] if named else None
    _mark_flags(axes, x, chart.points, flags, serials, centre=chart.centre_line)
    axes.set_ylabel(f"{chart.characteristic} ({chart.unit})" if chart.individuals else f"x̄ ({chart.unit})")
    axes.grid(False)


def _spec_lines(axes, chart: ControlChart, decimals: int) -> None:
    """LSL/USL on the individuals chart: to scale when near the data, else named at the panel's edge."""
    half = chart.ucl - chart.centre_line
    low, high = axes.get_ylim()
    for label, value in (("LSL", chart.capability.lower_limit), ("USL", chart.capability.upper_limit)):
        if value is None:
            continue
        if abs(value - chart.centre_line) <= SPEC_SCALE_LIMIT * half:
            axes.axhline(value, color=COLOURS["spec"], linewidth=1.1, linestyle="-.", zorder=2)
            _right_label(axes, value, f"{label} {value:.{decimals}f}", COLOURS["spec"])
            low, high = min(low, value - 0.05 * half), max(high, value + 0.05 * half)
        else:
            where = 0.98 if value > chart.centre_line else 0.02
            axes.text(
                1.01, where, f"{label} {value:.{decimals}f}\n(off scale)", transform=axes.transAxes,
                color=COLOURS["spec"], fontsize=7.5, va="top" if where > 0.5 else "bottom",
            )  # fmt: skip
    axes.set_ylim(low, high)


def _dispersion_panel(axes, chart: ControlChart, flags, decimals: int) -> None:
    x = _positions(chart, dispersion=True)
    size = 0.9 * _marker_size(len(x))
    axes.plot(x, chart.dispersion, "-o", color=COLOURS["points"], markersize=size, linewidth=0.8, zorder=3)
    short = "MR" if chart.individuals else "R"
    lines = [(f"UCL {short}", chart.dispersion_ucl, COLOURS["limits"], "--")]
    lines.append((f"{short}̄", chart.dispersion_centre, COLOURS["centre"], "-"))
    if chart.dispersion_lcl > 0.0:
        lines.append((f"LCL {short}", chart.dispersion_lcl, COLOURS["limits"], "--"))
    for label, value, colour, style in lines:
        axes.axhline(value, color=colour, linewidth=1.0, linestyle=style, zorder=2)
        _right_label(axes, value, f"{label} {value:.{decimals}f}", colour)
    # A moving range's flag is filed under the later of its two values; its place in the list is one less.
    offset = 1 if chart.individuals else 0
    _mark_flags(axes, x, chart.dispersion, {index - offset: rules for index, rules in flags.items()})
    axes.set_ylim(bottom=0.0)
    axes.set_ylabel(f"{chart.dispersion_name} ({chart.unit})")


def _right_label(axes, value: float, text: str, colour: str) -> None:
    axes.annotate(
        text, xy=(1.0, value), xycoords=("axes fraction", "data"), xytext=(4, 0), textcoords="offset points",
        va="center", ha="left", fontsize=7.5, color=colour, annotation_clip=False,
    )  # fmt: skip


def _marker_size(count: int) -> float:
    """Point markers that stay apart: 3.2 pt up to 60 points, smaller down to 1.2 pt for long series."""
    return max(1.2, min(3.2, 3.2 * math.sqrt(60.0 / max(count, 1))))


def _mark_flags(axes, x, values, flags, serials=None, centre: float | None = None) -> None:
    """Ring every flagged point in red and write the rules it completes beside it, on the side away from
    ``centre`` (above when None), with its serial when ``serials`` names one per point in ``flags``' order."""
    names = dict(zip(flags, serials)) if serials is not None else {}
    for index, rules in sorted(flags.items()):
        position, value = x[index], values[index]
        below = centre is not None and value < centre
        axes.plot([position], [value], "o", markersize=8, markerfacecolor="none",
                  markeredgecolor=COLOURS["flag"], markeredgewidth=1.4, zorder=4)  # fmt: skip
        axes.plot([position], [value], "o", markersize=3.4, color=COLOURS["flag"], zorder=5)
        text = ",".join(str(rule) for rule in sorted(set(rules)))
        if index in names:
            text += f" {names[index]}"
        axes.annotate(
            text, xy=(position, value), xytext=(0, -7 if below else 6),
            textcoords="offset points", ha="center", va="top" if below else "bottom", fontsize=7,
            color=COLOURS["flag"],
            fontweight="bold",
        )  # fmt: skip


def _serial_ticks(axes, chart: ControlChart) -> None:
    """Serials under the points when few enough to read; point numbers otherwise."""
    count = len(chart.points)
    if count <= MAX_SERIAL_TICKS:
        positions = list(range(1, count + 1))
        axes.set_xticks(positions)
        labels = [serial_text(chart.point_serial(i)) for i in range(count)]
        axes.set_xticklabels(labels, rotation=60, ha="right",
                             fontsize=6.5)  # fmt: skip
        axes.set_xlabel("serial" if chart.individuals else "serial closing the subgroup")
    else:
        from matplotlib.ticker import MaxNLocator

        axes.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=12))
        axes.set_xlabel("point (1 = oldest)" if chart.individuals else "subgroup (1 = oldest)")
    axes.set_xlim(0.3, count + 0.7)


def write_chart_figure(chart: ControlChart, path) -> bytes:
    """Write the chart's figure to ``path`` in the format its extension names (png, svg, pdf).

    Written whole or not at all (:func:`~metrology.foundation.files.save_figure`); the same chart
    gives the same bytes. Returns the bytes written.
    """
    return save_figure(chart_figure(chart), path)


def chart_svg(chart: ControlChart) -> str:
    """The figure as SVG markup for an HTML page (text kept as text, ids prefixed ``spc-``)."""
    return scoped_ids(svg_of(chart_figure(chart)), "spc-")


def chart_page(chart: ControlChart) -> str:
    """One self-contained HTML page of the chart (inline SVG and CSS, no script, nothing fetched)."""
    document = chart_document(chart)
    environment = page_environment("planner.archive")
    environment.filters["serial"] = serial_text
    decimals = number_decimals(chart)
    # The rules flagged at each value (a subgroup's at its last value, the one that closed it).
    flagged: dict[int, list[str]] = defaultdict(list)
    for violation in chart.violations:
        prefix = "" if violation.chart == "location" else ("MR " if chart.individuals else "R ")
        flagged[chart.members[violation.index][-1]].append(f"{prefix}{violation.rule}")

    def field(dotted: str, places: int | None = None, unit: str = "") -> Markup:
        value = lookup(document, dotted)
        if value is None:
            return Markup('<span class="null" data-field="{}">—</span>').format(dotted)
        text = f"{float(value):.{decimals if places is None else places}f}"
        suffix = Markup("&#8239;") + escape(unit) if unit else ""
        return Markup('<span class="num" data-field="{}">{}</span>{}').format(dotted, text, suffix)

    return environment.get_template("spc.html.j2").render(
        d=document, field=field, figure=Markup(chart_svg(chart)), decimals=decimals, flagged=flagged
    )
