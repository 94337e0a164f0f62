"""Straightening a learned path's approach stage: the same contact stage, reached directly.

Before the O-rings engage, moves cost nothing under Eq. 9, so a learned path may wander there
(out and back). :func:`straightened` keeps every move from the one that engages onward and makes
the approach direct; :func:`planner.planning.paper.plan` adds the straightened twin of each candidate.
"""

from __future__ import annotations

import numpy as np

from metrology.profile import DeviceProfile
from planner.model.paper import ACTIONS

__all__ = ["straightened"]


def straightened(actions, profile: DeviceProfile, action_table=ACTIONS) -> tuple[int, ...]:
    """The same path with its approach stage made direct.

    The moves before the engaging one are replaced by the same net lateral correction and the
    same axial travel made directly: every move steps each lateral axis toward its target and
    the depth toward its own until each is reached (diagonal moves first, then lateral-only
    moves if the axial travel runs out, then axial moves). The contact stage — and so the peak
    ``d_b`` and the verdict — is unchanged; the path has no more moves and no more actuator travel
    than before. The approach's offsets lie between the start and the offset at engagement on
    each axis (one axis: inside the range; two: the checker judges the range).

    Parameters
    ----------
    actions : sequence of int
        Indices into ``action_table``.
    profile : DeviceProfile
    action_table : tuple of tuple of int
        Moves as (lateral steps..., axial steps): :data:`planner.model.paper.ACTIONS` (one lateral axis,
        the default) or :data:`planner.model.vector.XY_ACTIONS` (x, y).

    Returns
    -------
    tuple of int
        The straightened actions (the input, when the path never engages).
    """
    moves = [tuple(action_table[a]) for a in actions]
    n_approach = profile.n_axial_moves - profile.n_contact_moves
    axial = 0
    for engage, move in enumerate(moves):
        axial += move[-1]
        if axial >= n_approach:
            break
    else:
        return tuple(int(a) for a in actions)
    remaining = [sum(move[axis] for move in moves[:engage]) for axis in range(len(moves[0]))]
    index = {tuple(move): i for i, move in enumerate(action_table)}
    direct = []
    while any(remaining):
        move = tuple(int(np.sign(r)) for r in remaining)
        direct.append(index[move])
        remaining = [r - m for r, m in zip(remaining, move)]
    return tuple(direct) + tuple(int(a) for a in actions[engage:])
