"""The dominant terms of a part's form, read off its fitted form field (:mod:`metrology.fitting.form`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.fitting.form import FORM_HARMONICS, N_CYLINDER_COLUMNS, FormField


@dataclass(frozen=True)
class FormTerms:
    """The dominant terms of a part's form (SPEC §3 "Form error"), from its fitted form field.

    Attributes
    ----------
    taper_mm_per_mm : float
        Radius change per mm along the axis direction (the field's linear axial term).
    barrel_mm : float, mm
        Radius at the band's middle above its ends (negative: a waist).
    harmonic_orders : tuple of int
        k of each harmonic (2: ovality, 3: three-lobe, …).
    harmonic_amplitudes_mm : tuple of float, mm
        Amplitude ``sqrt(a_k² + b_k²)`` of each (its peak-to-valley alone is twice it).
    method : str
        How the terms were obtained.
    """

    taper_mm_per_mm: float
    barrel_mm: float
    harmonic_orders: tuple
    harmonic_amplitudes_mm: tuple
    method: str = "robust least-squares form field (Tukey biweight)"


def form_terms(field: FormField | None) -> FormTerms:
    """The :class:`FormTerms` of a field (all zero when there is none)."""
    if field is None:
        return FormTerms(0.0, 0.0, FORM_HARMONICS, tuple(0.0 for _ in FORM_HARMONICS))
    form = field.coefficients[N_CYLINDER_COLUMNS:]
    harmonics = form[:-2].reshape(-1, 2)
    taper, barrel = form[-2], form[-1]
    return FormTerms(
        taper_mm_per_mm=float(taper / field.axial_half_span_mm),
        barrel_mm=float(-barrel),  # t2·(s² − ⟨s²⟩): the middle (s = 0) minus the ends (s = ±1) is −t2
        harmonic_orders=FORM_HARMONICS,
        harmonic_amplitudes_mm=tuple(float(a) for a in np.hypot(harmonics[:, 0], harmonics[:, 1])),
    )
