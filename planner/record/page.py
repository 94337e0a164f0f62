"""record.html: the record as one self-contained page, rendered with jinja2 from record.json's document.

Every number the page states is drawn from the document through :func:`field`, which marks it with the
document path it came from (``data-field="characteristics.3.measured_mm"``, and ``data-scale`` where it
is shown in other units, e.g. a probability in %), so a test — or a reader's tool — can check the page
against the JSON. Figures are inline SVG; the CSS is inline; there is no script and no external file.
"""

from __future__ import annotations

import os

from markupsafe import Markup, escape

from metrology.foundation.numbers import decimals_for
from planner.record.characteristics import CONFORMS, DOES_NOT_CONFORM, NO_TOLERANCE, UNDECIDED

TEMPLATE = "record.html.j2"
#: CSS class of each decision (colour and word together: the word alone must carry it in grey print).
DECISION_CLASSES = {CONFORMS: "ok", DOES_NOT_CONFORM: "bad", UNDECIDED: "undecided", NO_TOLERANCE: "none"}
OUTCOME_CLASSES = {"SAFE": "safe", "NO-GO": "nogo", "REFUSED": "refused"}
#: Symbols the page's fonts may lack, drawn the way drawings write them in plain text (cylindricity).
SYMBOLS_SHOWN = {"⌭": "/○/"}
#: The uncertainty budget's columns: pose.json's key, the heading, the scale to the unit shown, the unit.
BUDGET_QUANTITIES = (
    ("d_a_mm", "d_a", 1000.0, "µm"),
    ("theta_deg", "θ", 1000.0, "m°"),
    ("d_b_mm", "d_b", 1000.0, "µm"),
    ("inner_radius_mm", "inner radius", 1000.0, "µm"),
    ("outer_radius_mm", "outer radius", 1000.0, "µm"),
)


def budget_contributions(record: dict) -> list[str]:
    """The budget's rows: every contribution any quantity names, in order of first appearance, then
    ``combined`` (none where the pose carries no budget)."""
    budget = (record.get("pose") or {}).get("uncertainty_budget") or {}
    names: list[str] = []
    for key, *_ in BUDGET_QUANTITIES:
        names += [name for name in budget.get(key, {}) if name not in names and name != "combined"]
    return names + ["combined"] if names else []


def page_environment(package: str):
    """The jinja2 environment of a page rendered from ``package``'s ``templates`` folder: HTML escaped,
    an undefined name an error (a template's typo fails loudly), block tags' own lines left out."""
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader(package, "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def lookup(document: dict, dotted: str):
    """The value at a dotted path of a document (list indices as numbers): ``"pose.sigma.d_a_mm"``."""
    value = document
    for key in dotted.split("."):
        value = value[int(key)] if isinstance(value, list) else value[key]
    return value


def headline_and_detail(reason: str, paths=()) -> tuple[str, str]:
    """The outcome's reason as a one-line headline and the detail below it.

    The reason is a command's stderr line, ``error: FILE: problem: detail…`` or ``no safe path: why: …``:
    the headline is its first two clauses (the file by its base name, the full path being in the inputs
    table), the detail whatever follows. ``paths`` are the record's input paths, recognised as the file.
    """
    text = reason[len("error: ") :] if reason.startswith("error: ") else reason
    for path in sorted((p for p in paths if p), key=len, reverse=True):
        if text.startswith(f"{path}: "):
            text = f"{os.path.basename(path) or path}: {text[len(path) + 2 :]}"
            break
    clauses = text.split(": ")
    return ": ".join(clauses[:2]), ": ".join(clauses[2:])


def render_page(
    record: dict,
    *,
    residual_maps: list[tuple[str, str]],
    pose_figure: str | None,
    path_figure: str | None,
    refused_figures: list[tuple[str, str]] = (),
) -> str:
    """The record page's HTML.

    Parameters
    ----------
    record : dict
        record.json's document.
    residual_maps : list of (str, str)
        (caption, SVG markup) of each part's residual map.
    pose_figure, path_figure : str or None
        SVG markup of the pose and of the planned path (None where that step was not reached).
    refused_figures : list of (str, str)
        (caption, SVG markup) of the refused cloud and the fit that failed (a REFUSED record).
    """
    environment = page_environment("planner.record")

    def field(dotted: str, decimals: int, scale: float = 1.0, unit: str = "") -> Markup:
        value = lookup(record, dotted)
        if value is None:
            return Markup('<span class="null" data-field="{}">—</span>').format(dotted)
        text = f"{float(value) * scale:.{decimals}f}"
        scale_attr = Markup(' data-scale="{}"').format(f"{scale:g}") if scale != 1.0 else ""
        return Markup('<span class="num" data-field="{}"{}>{}</span>{}').format(
            dotted, scale_attr, text, Markup("&#8239;") + escape(unit) if unit else ""
        )

    reasons = record["outcome"]["reasons"]
    inputs = record["inputs"]
    paths = [inputs[role]["path"] for role in ("inner", "outer") if role in inputs]
    headline, detail = headline_and_detail(reasons[-1], paths) if reasons else ("", "")
    template = environment.get_template(TEMPLATE)
    return template.render(
        headline=headline,
        detail=detail,
        record=record,
        field=field,
        residual_maps=residual_maps,
        refused_figures=refused_figures,
        pose_figure=pose_figure,
        path_figure=path_figure,
        decision_classes=DECISION_CLASSES,
        outcome_class=OUTCOME_CLASSES[record["outcome"]["result"]],
        symbols=SYMBOLS_SHOWN,
        budget_quantities=BUDGET_QUANTITIES,
        budget_rows=budget_contributions(record),
        svg=lambda markup: Markup(markup),
        uncertainty_places=uncertainty_places,
    )


def uncertainty_places(expanded_u: float, at_least: int) -> int:
    """Decimals a measured value and its U are shown with: ``at_least``, or more where U needs them for its
    two significant digits (no U prints as zero)."""
    return max(at_least, decimals_for(expanded_u))
