"""Straightening a learned path's approach stage: the same contact stage, reached directly.

Before the O-rings engage, moves cost nothing under Eq. 9, so a learned path may wander there
(out and back). :func:`straightened` keeps every move from the one that engages onward and makes
the approach direct; :func:`planner.planning.plan` adds the straightened twin of each candidate.
"""

from __future__ import annotations

from metrology.profile import DeviceProfile
from planner.env import ACTIONS

__all__ = ["straightened"]


def straightened(actions, profile: DeviceProfile) -> tuple[int, ...]:
    """The same path with its approach stage made direct.

    The moves before the engaging one are replaced by the same net lateral correction and the
    same axial travel made directly: diagonal moves toward the target offset first, then
    lateral-only moves if the axial travel runs out, then axial moves. The contact stage — and
    so the peak ``d_b`` and the verdict — is unchanged; the path has no more moves and no more
    actuator travel than before, and its approach offsets lie between ``d_a`` and the offset at
    engagement (inside the range).

    Parameters
    ----------
    actions : sequence of int
        Indices into :data:`planner.env.ACTIONS`.
    profile : DeviceProfile

    Returns
    -------
    tuple of int
        The straightened actions (the input, when the path never engages).
    """
    moves = [ACTIONS[a] for a in actions]
    n_approach = profile.n_axial_moves - profile.n_contact_moves
    axial = 0
    for engage, (_, axial_steps) in enumerate(moves):
        axial += axial_steps
        if axial >= n_approach:
            break
    else:
        return tuple(int(a) for a in actions)
    lateral = sum(lat for lat, _ in moves[:engage])
    axial_before = sum(ax for _, ax in moves[:engage])
    side = 1 if lateral > 0 else -1
    diagonal = min(abs(lateral), axial_before)
    index = {move: i for i, move in enumerate(ACTIONS)}
    direct = ([index[(side, 1)]] * diagonal + [index[(side, 0)]] * (abs(lateral) - diagonal)
              + [index[(0, 1)]] * (axial_before - diagonal))
    return tuple(direct) + tuple(int(a) for a in actions[engage:])
