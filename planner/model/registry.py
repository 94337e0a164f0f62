"""The one registry of the contact models: each model's environment, its vectorised twin and its weights.

Everything that names a contact model's parts reads them here: the Gymnasium registration
(:mod:`planner.envs.paper`), what training and the weights file know of an environment
(:mod:`planner.envs.spec`), the shipped weights (:data:`planner.policy.policy_file.SHIPPED_POLICIES`), the
planner's table of each model's planner, checker and figure (:data:`planner.planning.models.CONTACT_MODELS`)
and ``oring train``. The environment ids and the ``--env`` values alone are in :mod:`planner.model.names`,
which imports nothing (the command line lists them without loading a model). Plain data, no Gymnasium and
no torch: the classes are named as
``"module:Class"`` and imported where they are made.
"""

from __future__ import annotations

from dataclasses import dataclass

from metrology.foundation.files import InputError
from planner.model.names import ENV_ID, ENV_ID_XY, TRAIN_ENV_OPTIONS
from planner.model.paper import ACTIONS, OBSERVATION_LAYOUT
from planner.model.symmetry import ObservationFrame
from planner.model.vector import XY_ACTIONS, XY_FRAME, XY_OBSERVATION_LAYOUT

__all__ = ["ContactModelEntry", "REGISTRY", "registry_entry", "entry_of_env", "TRAIN_ENV_OPTIONS"]


@dataclass(frozen=True)
class ContactModelEntry:
    """One contact model's environment and weights.

    Attributes
    ----------
    name : str
        ``"paper"`` or ``"vector"`` (SPEC §5).
    env_id : str
        The Gymnasium id its policy is trained in.
    env_entry_point : str
        The single environment, ``"module:Class"`` (what ``gymnasium.register`` is given).
    vec_env_name : str
        Its vectorised twin, ``"module:Class"`` (what the trainer steps).
    observation_layout : tuple of str
        Observation entries, in order.
    actions : tuple of tuple of int
        The action table (an action is an index into it).
    frame : ObservationFrame or None
        The symmetry a policy of this env is trained in; None = the raw observations.
    weights_file : str
        The shipped policy, inside ``planner/weights/``.
    train_option : str
        The ``oring train --env`` value that trains it.
    """

    name: str
    env_id: str
    env_entry_point: str
    vec_env_name: str
    observation_layout: tuple[str, ...]
    actions: tuple[tuple[int, ...], ...]
    frame: ObservationFrame | None
    weights_file: str
    train_option: str


#: Environment id → its ``oring train --env`` value (:data:`planner.model.names.TRAIN_ENV_OPTIONS`).
_TRAIN_OPTION_OF = {env_id: option for option, env_id in TRAIN_ENV_OPTIONS.items()}

REGISTRY: dict[str, ContactModelEntry] = {
    "paper": ContactModelEntry(
        "paper",
        ENV_ID,
        "planner.envs.paper:AssemblyEnv",
        "planner.envs.paper:VecAssemblyEnv",
        OBSERVATION_LAYOUT,
        ACTIONS,
        None,
        "ddqn_default.safetensors",
        _TRAIN_OPTION_OF[ENV_ID],
    ),
    "vector": ContactModelEntry(
        "vector",
        ENV_ID_XY,
        "planner.envs.vector:AssemblyXYEnv",
        "planner.envs.vector:VecAssemblyXYEnv",
        XY_OBSERVATION_LAYOUT,
        XY_ACTIONS,
        XY_FRAME,
        "ddqn_vector.safetensors",
        _TRAIN_OPTION_OF[ENV_ID_XY],
    ),
}


def registry_entry(name: str) -> ContactModelEntry:
    """The entry of contact model ``name``, or an :class:`InputError` naming the known ones."""
    if name not in REGISTRY:
        raise InputError(f"contact_model: {name!r} is not one of {tuple(REGISTRY)}")
    return REGISTRY[name]


def entry_of_env(env_id: str) -> ContactModelEntry:
    """The entry whose environment is ``env_id``, or an :class:`InputError` naming the known ones."""
    for entry in REGISTRY.values():
        if entry.env_id == env_id:
            return entry
    raise InputError(f"env: {env_id!r} is not one of {tuple(e.env_id for e in REGISTRY.values())}")
