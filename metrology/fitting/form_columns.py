"""The form field's columns at points of a surface, and the joint form step's design held by its blocks.

:func:`field_design` gives the columns of the form field (:mod:`metrology.fitting.form`) at points whose
place on the cylinder's surface is a :class:`SurfaceCoordinates`; :class:`JointColumns` the design of the
joint form step (each coaxial step's form terms estimated with the axis), one step's block at a time, and
its products over the points (:class:`JointProducts`), bit for bit those of the whole design.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.fitting.coaxial import N_SURFACE_BLOCKS

#: Harmonic orders of the form field (k = 1 is the axis offset, k = 0 the radius: the cylinder's own).
FORM_HARMONICS = (2, 3, 4, 5, 6)
N_CYLINDER_COLUMNS = 5  # c0 … c4 (metrology.fitting.form's model)


@dataclass(frozen=True)
class SurfaceCoordinates:
    """Where each point lies on the cylinder's surface.

    cos, sin : (m,) float — of the angle around the axis (in ``perpendicular_basis(direction)``);
    axial : (m,) float, mm — along the axis from the axis point.
    """

    cos: np.ndarray
    sin: np.ndarray
    axial: np.ndarray

    def take(self, index) -> "SurfaceCoordinates":
        return SurfaceCoordinates(self.cos[index], self.sin[index], self.axial[index])


def axial_scale(axial) -> tuple[float, float]:
    """(middle, half span) mm of the band along the axis: from its 0.1 % and 99.9 % quantiles, so a few
    strays on the cylinder's extension (inliers there, as far as the radius goes) do not stretch it."""
    low, high = np.quantile(axial, [0.001, 0.999])
    return 0.5 * float(low + high), max(0.5 * float(high - low), 1e-9)


def field_design(
    where: SurfaceCoordinates,
    s,
    mean_s_squared: float,
    *,
    cylinder_terms: bool = True,
    harmonics=FORM_HARMONICS,
    out=None,
) -> np.ndarray:
    """Columns (m, p) of the form field at ``where`` with scaled axial positions ``s`` (m,).

    Column-major: each column is written in one contiguous pass, and the normal equations' products
    over the points (``einsum`` over the rows) run twice as fast on contiguous columns. ``out`` (m, p):
    the array written (a slice of a larger column-major one: no copy) and returned; None: a new one.
    """
    cos, sin = where.cos, where.sin
    n_columns = (N_CYLINDER_COLUMNS if cylinder_terms else 0) + 2 * len(harmonics) + 2
    design = np.empty((cos.size, n_columns), order="F") if out is None else out
    column = 0
    if cylinder_terms:
        design[:, 0] = 1.0
        design[:, 1], design[:, 2] = cos, sin
        np.multiply(s, cos, out=design[:, 3])
        np.multiply(s, sin, out=design[:, 4])
        column = N_CYLINDER_COLUMNS
    # cos kθ + i sin kθ = (cos θ + i sin θ)^k, by repeated multiplication (no trigonometric calls), each
    # power written straight into its columns (a skipped order into scratch arrays).
    power_cos, power_sin = cos, sin
    order = 1
    product = np.empty(cos.size)
    for k in harmonics:
        while order < k:
            order += 1
            wanted = order == k
            next_cos = design[:, column] if wanted else np.empty(cos.size)
            next_sin = design[:, column + 1] if wanted else np.empty(cos.size)
            np.multiply(power_cos, cos, out=next_cos)
            next_cos -= np.multiply(power_sin, sin, out=product)
            np.multiply(power_cos, sin, out=next_sin)
            next_sin += np.multiply(power_sin, cos, out=product)
            power_cos, power_sin = next_cos, next_sin
        if k == 1:  # the first power is the angle's own cosine and sine
            design[:, column], design[:, column + 1] = cos, sin
        column += 2
    design[:, column] = s
    np.multiply(s, s, out=design[:, column + 1])
    np.subtract(design[:, column + 1], mean_s_squared, out=design[:, column + 1])
    return design


@dataclass
class JointProducts:
    """The products over the points of one pass over a joint design F (:meth:`JointColumns.products`).

    cross : (p, q) JᵀF; gram : (q, q) FᵀF; form : (m,) F·c, mm; gradient : (q,) or None, −Fᵀ(r − F·c);
    scores : (n_blocks, q) or None, each surface block's sums of −F's columns times ``r − F·c``.
    """

    cross: np.ndarray
    gram: np.ndarray
    form: np.ndarray
    gradient: np.ndarray | None = None
    scores: np.ndarray | None = None

    def normal(self, jacobian) -> np.ndarray:
        """``AᵀA`` of ``A = [J, −F]`` (J: ``jacobian`` (m, p))."""
        return np.block([[jacobian.T @ jacobian, -self.cross], [-self.cross.T, self.gram]])


class JointColumns:
    """The joint design F (m, K · n) at one axis, held by its steps' blocks: n the columns of the form
    terms ``harmonics`` (a cosine and a sine each), taper and barrel (:func:`field_design`'s).

    Every step carries its own form (its own columns on its own axial scale: a stepped part's steps are
    machined apart): step k's block F_k (m, n) is its columns on its rows, zero on the others'. F is never
    held whole (at two steps half of it is zeros): one block at a time is written into one array, and
    each product over the points is taken block by block over every row, as F's own would be: each entry
    a sum over the same rows in the same order, the zero rows adding exact zeros, so the same bits on one
    BLAS thread (as the command runs; a threaded BLAS may split a product by its width). On a narrow arc
    the weak direction amplifies any model error (a form evaluated at the start's angles, off by the axis
    move) a thousandfold, so the columns follow the axis (:meth:`move_to`); the angles' zero is held fixed.

    Parameters
    ----------
    points : (m, 3) float, mm
    step_of : (m,) int
        Step of each point (0 … K − 1).
    state : metrology.fitting.coaxial.Linearisation
        The first axis's: its ``basis[0]`` is the angles' zero, its axial positions set each step's
        axial scale (:func:`axial_scale`) and, at the first axis the columns are written at, ``⟨s²⟩``.
    harmonics : tuple of int
    """

    def __init__(self, points, step_of, state, harmonics):
        self._points = points
        self._harmonics = tuple(harmonics)
        self.n_columns = 2 * len(self._harmonics) + 2  # n, each step's
        self._reference = state.basis[0]
        n_steps = int(step_of.max()) + 1 if step_of.size else 1
        self._masks = [None] if n_steps == 1 else [step_of == k for k in range(n_steps)]
        # 1 on the step's rows, 0 elsewhere, as floats: a product with them is twice a boolean's speed.
        self._indicators = [None if mask is None else mask.astype(np.float64) for mask in self._masks]
        own = [state.axial if mask is None else state.axial[mask] for mask in self._masks]
        self._scales = [axial_scale(axial) if axial.size else (0.0, 1.0) for axial in own]
        self._means = [None] * n_steps  # ⟨s²⟩ of each step's rows at the first axis
        self._block = np.empty((points.shape[0], self.n_columns), order="F")
        self._held = None  # (axis, step) whose columns self._block holds
        self._axis = 0
        self._where = None
        self._grams = {}  # this axis's F_kᵀF_k

    def move_to(self, state, direction) -> None:
        """The columns from now on: at the axis through ``state.point`` along ``direction``."""
        self._where = _surface_at(self._points, state, self._reference, direction)
        self._axis += 1
        self._grams = {}

    def products(self, jacobian, residuals, coefficients, *, gradient=False, blocks=None) -> JointProducts:
        """One pass over the steps' blocks (the one held first) with J ``jacobian`` (m, p), r ``residuals``
        (m,) mm and c ``coefficients`` (q,): JᵀF, FᵀF, F·c; with ``gradient`` ``−Fᵀ(r − F·c)``; with
        ``blocks`` (m,) int, each point's surface block (:func:`metrology.fitting.coaxial.surface_blocks`),
        the blocks' scores of −F's columns, as :func:`metrology.fitting.coaxial.honest_covariance` takes
        them.

        A row of F_k off step k is zero: F_kᵀ takes ``r − F_k·c_k`` where ``r − F·c`` is wanted (the same
        on step k's rows) and F·c is the sum of the F_k·c_k (one of them not zero on each row).
        """
        width = self.n_columns
        n_form = width * len(self._masks)
        cross, gram = np.empty((jacobian.shape[1], n_form)), np.zeros((n_form, n_form))
        form = np.zeros(residuals.shape[0])
        form_gradient = np.empty(n_form) if gradient else None
        scores = None if blocks is None else np.empty((N_SURFACE_BLOCKS, n_form))
        for k in self._steps_held_first():
            block, columns = self._of_step(k), slice(k * width, (k + 1) * width)
            cross[:, columns] = jacobian.T @ block
            gram[columns, columns] = self._gram(k, block)
            own = residuals
            if coefficients[columns].any():  # F_k·0 is 0: the pass over F_k is saved
                shown = block @ coefficients[columns]
                form += shown
                own = residuals - shown
            if gradient:
                form_gradient[columns] = -(block.T @ own)
            if blocks is not None:
                negated = np.negative(own)
                for j in range(width):
                    weights = block[:, j] * negated
                    scores[:, columns.start + j] = np.bincount(
                        blocks, weights=weights, minlength=N_SURFACE_BLOCKS
                    )
        return JointProducts(cross, gram, form, form_gradient, scores)

    def _steps_held_first(self) -> list[int]:
        held = [self._held[1]] if self._held is not None and self._held[0] == self._axis else []
        return held + [k for k in range(len(self._masks)) if k not in held]

    def _gram(self, k: int, block) -> np.ndarray:
        if k not in self._grams:
            self._grams[k] = block.T @ block
        return self._grams[k]

    def _of_step(self, k: int) -> np.ndarray:
        """F_k at the present axis, written into the one array unless it holds it already."""
        if self._held == (self._axis, k):
            return self._block
        middle, half = self._scales[k]
        s = np.clip((self._where.axial - middle) / half, -1.0, 1.0)
        if self._means[k] is None:
            own = s if self._masks[k] is None else s[self._masks[k]]
            self._means[k] = float(np.mean(own * own)) if own.size else 0.0
        field_design(
            self._where, s, self._means[k], cylinder_terms=False, harmonics=self._harmonics, out=self._block
        )
        if self._indicators[k] is not None:  # × 1 on the step's rows (the same values), × 0 elsewhere
            np.multiply(self._block, self._indicators[k][:, None], out=self._block)
        self._held = (self._axis, k)
        return self._block


def _surface_at(points, state, reference, direction) -> SurfaceCoordinates:
    """Where ``points`` lie on the surface of the axis through ``state.point`` along ``direction``, the
    angles' zero toward ``reference`` (⟂ the axis): the joint design's coordinates."""
    u = reference - (reference @ direction) * direction
    u /= np.linalg.norm(u)
    v = np.cross(direction, u)
    offsets = points - state.point
    along_u, along_v = offsets @ u, offsets @ v
    del offsets
    distance = np.maximum(np.hypot(along_u, along_v), 1e-300)
    return SurfaceCoordinates(
        np.divide(along_u, distance, out=along_u), np.divide(along_v, distance, out=along_v), state.axial
    )
