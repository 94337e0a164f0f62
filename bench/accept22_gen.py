"""accept22: an independent one-sided laser view of a spigot/bore pair, written from the geometry
(numpy only).

Outer part (local frame = assembly frame): annular front face at z = 0 (r 40.4..48 mm), bore r = 40 mm for
z in [0.6, 25]. Inner part (its own frame): spigot r = 39.8 mm for z in [-25, -0.6], leading end at z = 0.
The inner axis crosses the mating plane (z = 0 of the outer) at offset d_a, tilted by theta; the inner's
leading face waits gap mm in front of the mouth. One scanner at azimuth phi_c (300 mm off, 150 mm in front):
the spigot's near side and the bore's far wall over an arc of `view_deg`; the front face's near side.
Noise along the normal, uniform strays in the bounding box, optional grazing bias along the beam.

``draw_form`` and ``draw_bias`` draw a part's form and a scanner's bias as SPEC §3 states the class
("parts ideal or formed within their tolerance, a scanner within its specification"), written from the
drawing's prior as the product documents it (docs/metrology.md §6.5), not from its code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Spec:
    view_deg: float
    d_a_mm: float
    theta_deg: float
    form: str = "ideal"  # ideal | oval | lobe3
    form_on: str = "outer"  # which part carries the form
    amp_mm: float = 0.020
    noise_mm: float = 0.020
    strays: float = 0.03
    points: int = 15000
    bias_um: tuple = (0.0, 0.0)  # (head-on, scale): bias = b0 + b1*(1/cos i - 1), capped at 40 µm
    # spec-mix: the grazing term b1*(1/cos i - 1) alone capped at this (µm; None: the total at 40 µm)
    grazing_cap_um: float | None = None
    # form == "field": each part's radial form (mm), FIELD_TERMS' order; () is ideal
    form_in_mm: tuple = ()
    form_out_mm: tuple = ()
    r_in_mm: float = 39.8
    r_out_mm: float = 40.0
    gap_mm: float = 3.0
    phi_c_rad: float | None = None  # the scanner's azimuth (None: drawn); fixed on a station


def _rot_z_to(u):
    z = np.array([0.0, 0, 1])
    v = np.cross(z, u)
    s, c = np.linalg.norm(v), float(z @ u)
    if s < 1e-15:
        return np.eye(3)
    k = v / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


#: The form field's terms: cos kφ, sin kφ for k = 2..6, then taper s and barrel s² − 1/3, with
#: s = 2(z − z_mid)/(z1 − z0) over the part's band (−1 … 1).
HARMONICS = (2, 3, 4, 5, 6)
FIELD_TERMS = tuple(f"{t}{k}" for k in HARMONICS for t in ("cos", "sin")) + ("taper", "barrel")


def field(coeffs_mm, phi, s):
    """Radial form (mm) of a part with ``coeffs_mm`` (FIELD_TERMS' order) at azimuths phi, scaled axial s."""
    c = np.asarray(coeffs_mm, float)
    out = c[-2] * s + c[-1] * (s**2 - 1.0 / 3.0)
    for j, k in enumerate(HARMONICS):
        out = out + c[2 * j] * np.cos(k * phi) + c[2 * j + 1] * np.sin(k * phi)
    return out


def zone_mm(coeffs_mm, n_phi=720, n_s=41):
    """Peak-to-valley of the radial form about the true axis over the whole part (≥ its minimum zone)."""
    phi, s = np.meshgrid(np.linspace(0, 2 * math.pi, n_phi, endpoint=False), np.linspace(-1, 1, n_s))
    f = field(coeffs_mm, phi, s)
    return float(f.max() - f.min())


def prior_variances(amplitude_mm):
    """The drawing's prior as the product states it (docs/metrology.md §6.5, SPEC §3): the whole form's
    expected variance over the surface is one harmonic's of amplitude A (A²/2); 80 % of it on the
    harmonics, each k's share ∝ 1/k, cos and sin each that variance; the rest on taper and barrel in
    halves, each scaled by its term's mean square over a uniform band (s: 1/3; s² − 1/3: 4/45)."""
    total = 0.5 * amplitude_mm**2
    w = np.array([1.0 / k for k in HARMONICS])
    harm = np.repeat(0.8 * total * w / w.sum(), 2)
    prof = 0.5 * 0.2 * total
    return np.r_[harm, 3.0 * prof, 45.0 / 4.0 * prof]


def draw_form(rng, amplitude_mm, variant="prior"):
    """A part's form within the drawing: (coefficients mm, how it was drawn).

    ``prior``: every term Gaussian with :func:`prior_variances`; a draw whose zone exceeds the
    tolerance 2A is scaled onto it (shape kept; a conforming part may sit at its zone's edge).
    ``harmonic``: one harmonic k ∈ 2..6 at the full amplitude A (zone 2A), random phase.
    """
    if variant == "harmonic":
        k = int(rng.integers(2, 7))
        ph = rng.uniform(0, 2 * math.pi)
        c = np.zeros(len(FIELD_TERMS))
        j = HARMONICS.index(k)
        c[2 * j], c[2 * j + 1] = amplitude_mm * math.cos(ph), -amplitude_mm * math.sin(ph)
        return c, dict(variant=variant, k=k, scaled=1.0)
    c = rng.normal(size=len(FIELD_TERMS)) * np.sqrt(prior_variances(amplitude_mm))
    z = zone_mm(c)
    scale = min(1.0, 2 * amplitude_mm / z)
    return c * scale, dict(variant=variant, zone_drawn_mm=round(z, 5), scaled=round(scale, 4))


#: Incidences beyond this read as at it (the generator's clip; it biases every point it makes).
GRAZING_CLIP_DEG = 85.0


def draw_bias(rng, form_mpe_mm, size_mpe_mm, b1_max_um=8.0):
    """A scanner's grazing law within its class: (b0 µm, b1 µm, cap µm).

    bias = b0 + min(b1·(1/cos i − 1), cap) along the beam. A constant reading b0 along the beam changes
    a sphere's fitted diameter by about 2·b0, so |b0| ≤ P_Size/2 (ISO 10360-8's size error); the grazing
    term is what the sphere fit cannot absorb, the probing form error's systematic part, so its range
    over the incidences the generator makes is capped at P_Form; b1 ∈ [0, b1_max_um] (table-bias's 8 µm
    reaches 25 µm at 76° incidence).
    """
    b0 = rng.uniform(-0.5, 0.5) * 1e3 * size_mpe_mm
    b1 = rng.uniform(0.0, b1_max_um)
    return float(b0), float(b1), 1e3 * form_mpe_mm


def _form(phi, s, kind, amp, phase, coeffs):
    if kind == "field":
        return field(coeffs, phi, s) if len(coeffs) else np.zeros_like(phi)
    if kind == "ideal":
        return np.zeros_like(phi)
    k = {"oval": 2, "lobe3": 3}[kind]
    return amp * np.cos(k * phi + phase)


def _cyl(rng, n, r, z0, z1, phi_c, view_rad, kind, amp, phase, sign, coeffs=()):
    """Points on a cylinder arc (area-uniform), normal pointing to the scanner side (sign +1 outward)."""
    phi = phi_c + (rng.random(n) - 0.5) * view_rad
    z = z0 + (z1 - z0) * rng.random(n)
    s = (2 * z - (z0 + z1)) / (z1 - z0)
    rr = r + _form(phi, s, kind, amp, phase, coeffs)
    p = np.c_[rr * np.cos(phi), rr * np.sin(phi), z]
    nrm = sign * np.c_[np.cos(phi), np.sin(phi), np.zeros(n)]
    return p, nrm


def make(spec: Spec, seed: int):
    rng = np.random.default_rng(seed)
    view = math.radians(spec.view_deg)
    phi_c = rng.uniform(0, 2 * math.pi)
    if spec.phi_c_rad is not None:
        phi_c = spec.phi_c_rad
    ph_in, ph_out = rng.uniform(0, 2 * math.pi, 2)
    k_in = spec.form if spec.form_on in ("inner", "both") else "ideal"
    k_out = spec.form if spec.form_on in ("outer", "both") else "ideal"
    th = math.radians(spec.theta_deg)
    psi, beta = rng.uniform(0, 2 * math.pi, 2)
    u = np.array([math.sin(th) * math.cos(psi), math.sin(th) * math.sin(psi), math.cos(th)])
    crossing = spec.d_a_mm * np.array([math.cos(beta), math.sin(beta), 0.0])
    lead = crossing - spec.gap_mm / math.cos(th) * u
    R_in = _rot_z_to(u)
    viewpoint = np.array([300 * math.cos(phi_c), 300 * math.sin(phi_c), -150.0])
    # inner: near side, in its local frame the scanner azimuth is ~phi_c (tilt is tiny)
    n_in = spec.points
    p, nrm = _cyl(
        rng, n_in, spec.r_in_mm, -25.0, -0.6, phi_c, view, k_in, spec.amp_mm, ph_in, +1, spec.form_in_mm
    )
    p_in = lead + p @ R_in.T
    n_in_w = nrm @ R_in.T
    # outer: far wall of the bore (85 %) + near side of the front face (15 %)
    n_b = int(0.85 * spec.points)
    pb, nb = _cyl(
        rng,
        n_b,
        spec.r_out_mm,
        0.6,
        25.0,
        phi_c + math.pi,
        view,
        k_out,
        spec.amp_mm,
        ph_out,
        -1,
        spec.form_out_mm,
    )
    n_f = spec.points - n_b
    rf = np.sqrt(rng.uniform(40.4**2, 48.0**2, n_f))
    phf = phi_c + (rng.random(n_f) - 0.5) * min(view, math.radians(200))
    pf = np.c_[rf * np.cos(phf), rf * np.sin(phf), np.zeros(n_f)]
    nf = np.tile([0.0, 0, -1], (n_f, 1))
    p_out, n_out = np.r_[pb, pf], np.r_[nb, nf]
    out = []
    for pts, nr in ((p_in, n_in_w), (p_out, n_out)):
        pts = pts + rng.normal(0, spec.noise_mm, len(pts))[:, None] * nr
        if spec.bias_um[0] or spec.bias_um[1]:
            beam = pts - viewpoint
            beam /= np.linalg.norm(beam, axis=1)[:, None]
            cos_i = np.clip(np.abs(np.sum(beam * nr, axis=1)), math.cos(math.radians(GRAZING_CLIP_DEG)), 1)
            grazing_um = spec.bias_um[1] * (1 / cos_i - 1)
            if spec.grazing_cap_um is None:
                b_mm = 1e-3 * np.minimum(spec.bias_um[0] + grazing_um, 40.0)
            else:
                b_mm = 1e-3 * (spec.bias_um[0] + np.minimum(grazing_um, spec.grazing_cap_um))
            pts = pts + b_mm[:, None] * beam  # reads farther along the beam
        lo, hi = pts.min(0) - 5, pts.max(0) + 5
        n_s = int(spec.strays * len(pts))
        pts = np.r_[pts, lo + (hi - lo) * rng.random((n_s, 3))]
        out.append(pts[rng.permutation(len(pts))])
    # a scanner frame far from the assembly frame
    Rw = _rot_z_to(np.array([0.6, -0.4, -0.69]) / np.linalg.norm([0.6, -0.4, -0.69]))
    tw = np.array([-90.0, 160.0, -420.0])
    world = [q @ Rw.T + tw for q in out]
    truth = dict(d_a=spec.d_a_mm, theta=spec.theta_deg, d_b=spec.d_a_mm + 40 * math.sin(th))
    return world[0], world[1], viewpoint @ Rw.T + tw, truth


def write(path, pts):
    np.savetxt(path, pts, fmt="%.6f")
