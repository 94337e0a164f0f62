"""The form fit's shortcuts give the very numbers of the plain computations they replace.

The joint fit's design F (m, K · 12) is held by its steps' blocks (each step's columns on its rows, zero on
the others'), one block at a time; its products over the points are taken block by block. The plain way
forms F whole (zeros included) and takes each product once: the two must agree bit for bit, or a pose
would move in its last digit. A form field is evaluated by runs of points, the plain way at every point
in one product: the same. On one BLAS thread, as the command runs (``cli.py``): a threaded BLAS may
split a product by its width, and then a block's sums differ from the whole's in their last bits. The
checks run in a process of their own started so (this one's BLAS runs as many threads as it likes).
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from metrology.fitting import form
from metrology.fitting.coaxial import (
    N_SURFACE_BLOCKS,
    block_normal,
    honest_covariance,
    linearise,
    surface_blocks,
)
from metrology.fitting.form_columns import JointColumns
from metrology.fitting.geometry import perpendicular_basis


def _two_step_part(n_points: int, seed: int):
    """Points of a two-step part (radii 40 and 38 mm, rows of the steps interleaved), its step of each
    point, and an axis near the true one (direction, point, radii)."""
    rng = np.random.default_rng(seed)
    direction = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    u, v = perpendicular_basis(direction)
    step_of = (rng.random(n_points) < 0.3).astype(np.int64)
    radii = np.where(step_of == 0, 40.0, 38.0)
    angle = rng.uniform(0.0, 2.0 * np.pi, n_points)
    axial = np.where(step_of == 0, rng.uniform(0.0, 30.0, n_points), rng.uniform(-12.0, 0.0, n_points))
    radial = radii + 0.01 * np.cos(3.0 * angle) + rng.normal(scale=0.002, size=n_points)
    centre = np.array([120.0, -35.0, 60.0])
    points = (
        centre
        + axial[:, None] * direction
        + radial[:, None] * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v)
    )
    tilted = direction + 1e-4 * u
    return points, step_of, (tilted / np.linalg.norm(tilted), centre + 0.01 * v, np.array([40.0, 38.0]))


def _plain_design(points, step_of, state, reference, direction, scales, means):
    """The dense design (m, K · 12): each step's columns of its gathered rows scattered into zeros."""
    u = reference - (reference @ direction) * direction
    u /= np.linalg.norm(u)
    v = np.cross(direction, u)
    offsets = points - state.point
    along_u, along_v = offsets @ u, offsets @ v
    distance = np.maximum(np.hypot(along_u, along_v), 1e-300)
    n_steps = len(scales)
    design = np.zeros((points.shape[0], form.N_JOINT_COLUMNS * n_steps), order="F")
    for k, (middle, half) in enumerate(scales):
        mask = step_of == k
        s = np.clip((state.axial[mask] - middle) / half, -1.0, 1.0)
        where = form.SurfaceCoordinates(
            along_u[mask] / distance[mask], along_v[mask] / distance[mask], state.axial[mask]
        )
        columns = slice(k * form.N_JOINT_COLUMNS, (k + 1) * form.N_JOINT_COLUMNS)
        design[mask, columns] = form.field_design(
            where, s, means[k], cylinder_terms=False, harmonics=form.JOINT_HARMONICS
        )
    return design


def check_the_joint_products_by_blocks_are_the_dense_designs(n_points):
    """As the joint step takes them: at the first axis (coefficients 0), at a moved one, and then with
    the Jacobian and residuals of the next linearisation, the columns left where they were."""
    points, step_of, (direction, point, radii) = _two_step_part(n_points, n_points)
    state = linearise(points, step_of, point, direction, radii)
    reference = state.basis[0]
    scales = [form.axial_scale(state.axial[step_of == k]) for k in range(2)]
    first_s = [np.clip((state.axial[step_of == k] - m) / h, -1.0, 1.0) for k, (m, h) in enumerate(scales)]
    means = [float(np.mean(s * s)) for s in first_s]
    columns = JointColumns(points, step_of, state, form.JOINT_HARMONICS)
    coefficients = np.zeros(2 * form.N_JOINT_COLUMNS)
    rng = np.random.default_rng(1)
    for turn in range(3):
        if turn > 0:
            state = linearise(
                points, step_of, state.point + 0.003 * reference, direction, radii + 0.001 * turn
            )
            coefficients = rng.normal(scale=1e-3, size=coefficients.size)
        if turn < 2:
            columns.move_to(state, direction)
            at = state  # where the columns are
        block = surface_blocks(state.jacobian, state.axial)
        products = columns.products(
            state.jacobian, state.residuals, coefficients, gradient=True, blocks=block
        )
        design = _plain_design(points, step_of, at, reference, direction, scales, means)
        residuals = state.residuals - design @ coefficients
        assert products.cross.tobytes() == (state.jacobian.T @ design).tobytes()
        assert products.gram.tobytes() == (design.T @ design).tobytes()
        assert products.form.tobytes() == (design @ coefficients).tobytes()
        assert products.gradient.tobytes() == (-(design.T @ residuals)).tobytes()
        plain_scores = np.stack(
            [np.bincount(block, np.negative(c) * residuals, N_SURFACE_BLOCKS) for c in design.T], axis=1
        )
        assert products.scores.tobytes() == plain_scores.tobytes()


def check_the_honest_covariance_of_a_form_held_in_pieces_is_the_pairs():
    points, step_of, (direction, point, radii) = _two_step_part(5_003, 7)
    state = linearise(points, step_of, point, direction, radii)
    design = _plain_design(
        points,
        step_of,
        state,
        state.basis[0],
        direction,
        [form.axial_scale(state.axial[step_of == k]) for k in range(2)],
        [0.3, 0.3],
    )
    dof = points.shape[0] - design.shape[1] - state.jacobian.shape[1]
    precision = np.concatenate([np.zeros(state.jacobian.shape[1]), np.full(design.shape[1], 1e-2)])
    block = surface_blocks(state.jacobian, state.axial)
    scores = np.stack([np.bincount(block, -c * state.residuals, N_SURFACE_BLOCKS) for c in design.T], axis=1)
    pair = honest_covariance((state.jacobian, design), state.residuals, state.axial, dof, precision)
    pieces = honest_covariance(
        state.jacobian,
        state.residuals,
        state.axial,
        dof,
        precision,
        normal=block_normal(state.jacobian, design, state.residuals)[0],
        further_scores=scores,
    )
    assert pieces.tobytes() == pair.tobytes()


def check_the_field_evaluated_by_runs_is_the_one_products():
    rng = np.random.default_rng(5)
    for n_points in (3, 65_538, 65_539, 131_075, 131_072 + 4_095, 200_001):
        angle = rng.uniform(0.0, 2.0 * np.pi, n_points)
        where = form.SurfaceCoordinates(np.cos(angle), np.sin(angle), rng.normal(scale=10.0, size=n_points))
        field = form.FormField(
            coefficients=rng.normal(scale=1e-3, size=form.N_CYLINDER_COLUMNS + form.N_FORM_COLUMNS),
            axial_middle_mm=0.5,
            axial_half_span_mm=9.0,
            mean_s_squared=0.35,
            sigma_mm=0.002,
        )
        for cylinder_terms in (True, False):
            coefficients = field.coefficients[0 if cylinder_terms else form.N_CYLINDER_COLUMNS :]
            plain = field.design(where, cylinder_terms=cylinder_terms) @ coefficients
            assert field.evaluate(where, cylinder_terms=cylinder_terms).tobytes() == plain.tobytes()


def test_on_one_blas_thread_the_shortcuts_give_the_plain_bits():
    repo = Path(__file__).resolve().parents[1]
    run = subprocess.run(
        [sys.executable, __file__],
        env=dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(repo)),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["997", "20011", "covariance", "evaluate"]


@pytest.mark.parametrize("harmonics", [form.FORM_HARMONICS, (1, 3, 6)])
def test_the_field_written_into_a_slice_is_the_field(harmonics):
    rng = np.random.default_rng(3)
    angle = rng.uniform(0.0, 2.0 * np.pi, 4_001)
    where = form.SurfaceCoordinates(np.cos(angle), np.sin(angle), rng.normal(size=angle.size))
    s = rng.uniform(-1.0, 1.0, angle.size)
    for cylinder_terms in (True, False):
        alone = form.field_design(where, s, 0.3, cylinder_terms=cylinder_terms, harmonics=harmonics)
        larger = np.full((angle.size, alone.shape[1] + 3), 7.0, order="F")
        written = form.field_design(
            where, s, 0.3, cylinder_terms=cylinder_terms, harmonics=harmonics, out=larger[:, 2:-1]
        )
        assert np.shares_memory(written, larger)
        assert larger[:, 2:-1].tobytes() == alone.tobytes()
        assert np.all(larger[:, :2] == 7.0) and np.all(larger[:, -1] == 7.0)


if __name__ == "__main__":  # the checks on one BLAS thread (see the module docstring)
    for size in (997, 20_011):
        check_the_joint_products_by_blocks_are_the_dense_designs(size)
        print(size)
    check_the_honest_covariance_of_a_form_held_in_pieces_is_the_pairs()
    print("covariance")
    check_the_field_evaluated_by_runs_is_the_one_products()
    print("evaluate")
