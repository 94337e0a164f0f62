"""accept22: an independent one-sided laser view of a spigot/bore pair, written from the geometry
(numpy only).

Outer part (local frame = assembly frame): annular front face at z = 0 (r 40.4..48 mm), bore r = 40 mm for
z in [0.6, 25]. Inner part (its own frame): spigot r = 39.8 mm for z in [-25, -0.6], leading end at z = 0.
The inner axis crosses the mating plane (z = 0 of the outer) at offset d_a, tilted by theta; the inner's
leading face waits gap mm in front of the mouth. One scanner at azimuth phi_c (300 mm off, 150 mm in front):
the spigot's near side and the bore's far wall over an arc of `view_deg`; the front face's near side.
Noise along the normal, uniform strays in the bounding box, optional grazing bias along the beam.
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


def _form(phi, kind, amp, phase):
    if kind == "ideal":
        return np.zeros_like(phi)
    k = {"oval": 2, "lobe3": 3}[kind]
    return amp * np.cos(k * phi + phase)


def _cyl(rng, n, r, z0, z1, phi_c, view_rad, kind, amp, phase, sign):
    """Points on a cylinder arc (area-uniform), normal pointing to the scanner side (sign +1 outward)."""
    phi = phi_c + (rng.random(n) - 0.5) * view_rad
    z = z0 + (z1 - z0) * rng.random(n)
    rr = r + _form(phi, kind, amp, phase)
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
    k_in = spec.form if spec.form_on == "inner" else "ideal"
    k_out = spec.form if spec.form_on == "outer" else "ideal"
    th = math.radians(spec.theta_deg)
    psi, beta = rng.uniform(0, 2 * math.pi, 2)
    u = np.array([math.sin(th) * math.cos(psi), math.sin(th) * math.sin(psi), math.cos(th)])
    crossing = spec.d_a_mm * np.array([math.cos(beta), math.sin(beta), 0.0])
    lead = crossing - spec.gap_mm / math.cos(th) * u
    R_in = _rot_z_to(u)
    viewpoint = np.array([300 * math.cos(phi_c), 300 * math.sin(phi_c), -150.0])
    # inner: near side, in its local frame the scanner azimuth is ~phi_c (tilt is tiny)
    n_in = spec.points
    p, nrm = _cyl(rng, n_in, spec.r_in_mm, -25.0, -0.6, phi_c, view, k_in, spec.amp_mm, ph_in, +1)
    p_in = lead + p @ R_in.T
    n_in_w = nrm @ R_in.T
    # outer: far wall of the bore (85 %) + near side of the front face (15 %)
    n_b = int(0.85 * spec.points)
    pb, nb = _cyl(rng, n_b, spec.r_out_mm, 0.6, 25.0, phi_c + math.pi, view, k_out, spec.amp_mm, ph_out, -1)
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
            cos_i = np.clip(np.abs(np.sum(beam * nr, axis=1)), math.cos(math.radians(85)), 1)
            b_mm = 1e-3 * np.minimum(spec.bias_um[0] + spec.bias_um[1] * (1 / cos_i - 1), 40.0)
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
