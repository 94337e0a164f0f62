"""The learned planner's weights on disk: save, load, validate.

Weights file (``torch.save`` of plain data, loadable with ``torch.load(weights_only=True)``)::

    {"state_dict": {name: tensor},
     "metadata": {"format": "oring.policy/1", "algorithm", "dueling", "hidden_sizes",
                  "observation_layout", "actions", "profile", "train_config", "seed",
                  "env_steps", "sha256"}}

``sha256`` is the digest of the state dict's content (names, dtypes, shapes and bytes, in name
order), so a file whose tensors were altered is caught even when it still unpickles. A file is
refused when its observation layout or actions differ from :mod:`planner.env`'s, or when it was
trained for a profile whose environment keys (:data:`ENV_PROFILE_KEYS`) differ from the one in use.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from metrology.files import InputError, atomic_write_bytes, read_input
from metrology.profile import DeviceProfile
from planner.env import ACTIONS, OBSERVATION_LAYOUT
from planner.network import QNetwork

__all__ = ["POLICY_FORMAT", "DEFAULT_WEIGHTS", "ENV_PROFILE_KEYS", "Policy", "default_weights_path",
           "save_policy", "load_policy", "policy_from_training", "require_trained_for"]

POLICY_FORMAT = "oring.policy/1"
#: Shipped weights, inside the package (``planner/weights/``).
DEFAULT_WEIGHTS = "ddqn_default.pt"
#: Profile keys that change the environment the policy was trained in (dynamics, reward, start
#: distribution). The radii, the damage-model numbers and the verdict's ``max_p_damage`` do not:
#: a policy stays valid for them (``max_p_damage`` only narrows the start distribution, inside the
#: one a policy trained at the paper's rule has seen).
ENV_PROFILE_KEYS = ("lever_mm", "insertion_mm", "contact_start", "capture_range_mm", "d_bmax_mm",
                    "lateral_step_mm", "axial_step_mm")
_REQUIRED_METADATA = ("algorithm", "dueling", "hidden_sizes", "observation_layout", "actions", "profile", "sha256")


@dataclass(frozen=True)
class Policy:
    """A trained Q-network with the metadata it was saved with.

    Attributes
    ----------
    net : QNetwork
        On the CPU, eval mode: ``(b, obs_dim) float32 -> (b, n_actions)``.
    metadata : dict
        The weights file's metadata (see module docstring).
    name : str
        File name it was loaded from (or "<in memory>").
    sha256 : str
        Content digest of the state dict.
    """

    net: Any
    metadata: dict
    name: str
    sha256: str

    @property
    def algorithm(self) -> str:
        """``"ddqn"`` or ``"dqn"`` (with ``dueling`` in the metadata)."""
        return str(self.metadata["algorithm"])


def default_weights_path() -> Path:
    """The shipped weights file, ``planner/weights/ddqn_default.pt``."""
    return Path(str(resources.files("planner") / "weights" / DEFAULT_WEIGHTS))


def save_policy(result, path, *, profile: DeviceProfile) -> str:
    """Write a trained net's weights file (atomically) and return its content sha256.

    Parameters
    ----------
    result : TrainResult
        From :func:`planner.dqn.train`: its online net, config and env steps are saved.
    path : path-like
        Output ``.pt`` file.
    profile : DeviceProfile
        Profile the net was trained for.
    """
    state_dict = {k: v.detach().cpu().clone() for k, v in result.online.state_dict().items()}
    metadata = _metadata(state_dict, result, profile)
    buffer = io.BytesIO()
    torch.save({"state_dict": state_dict, "metadata": metadata}, buffer)
    atomic_write_bytes(Path(path), buffer.getvalue())
    return metadata["sha256"]


def policy_from_training(result, profile: DeviceProfile) -> Policy:
    """Wrap a :class:`planner.dqn.TrainResult` as an in-memory :class:`Policy` (no file)."""
    state_dict = {k: v.detach().cpu() for k, v in result.online.state_dict().items()}
    metadata = _metadata(state_dict, result, profile)
    return Policy(net=result.online, metadata=metadata, name="<in memory>", sha256=metadata["sha256"])


def load_policy(path=None, *, profile: DeviceProfile | None = None) -> Policy:
    """Load a weights file, on the CPU, with ``weights_only=True``.

    Parameters
    ----------
    path : path-like or None
        Weights file; None = the shipped ``planner/weights/ddqn_default.pt``.
    profile : DeviceProfile or None
        When given, the policy must have been trained for it (:func:`require_trained_for`).

    Raises
    ------
    InputError
        Missing, unreadable, corrupted or wrong-format file (the message starts with its name);
        observation/action layout different from :mod:`planner.env`'s; profile mismatch.
    """
    name = str(path) if path is not None else f"planner/weights/{DEFAULT_WEIGHTS}"
    raw = read_input(path, "policy file") if path is not None else default_weights_path().read_bytes()
    metadata, state_dict = _read_blob(raw, name)
    sha = _state_dict_sha256(state_dict)
    if sha != metadata["sha256"]:
        raise InputError(f"{name}: weights content sha256 {sha[:12]}… does not match the recorded "
                         f"{str(metadata['sha256'])[:12]}…: the file is corrupted")
    layout, actions = _env_layout()
    if list(metadata["observation_layout"]) != layout or [list(a) for a in metadata["actions"]] != actions:
        raise InputError(f"{name}: trained for observation layout {metadata['observation_layout']} and "
                         f"actions {metadata['actions']}, but the environment has {layout} and {actions}: "
                         f"retrain with `oring train`")
    policy_name = Path(name).name
    if profile is not None:
        _require_profile(name, metadata["profile"], profile)
    net = QNetwork(len(layout), len(actions), tuple(metadata["hidden_sizes"]), bool(metadata["dueling"]))
    try:
        net.load_state_dict(state_dict)
    except RuntimeError as err:
        raise InputError(f"{name}: state_dict does not fit the network its metadata describes") from err
    net.eval()
    return Policy(net=net, metadata=metadata, name=policy_name, sha256=sha)


def require_trained_for(policy: Policy, profile: DeviceProfile) -> None:
    """Raise the one-line "retrain" :class:`InputError` when ``policy`` was trained for another
    environment than ``profile``'s (:data:`ENV_PROFILE_KEYS`)."""
    _require_profile(policy.name, policy.metadata["profile"], profile)


def _require_profile(name: str, trained: dict, profile: DeviceProfile) -> None:
    in_use = profile.to_dict()
    differing = [k for k in ENV_PROFILE_KEYS
                 if not np.isclose(float(trained.get(k, np.nan)), float(in_use[k]), rtol=1e-9, atol=1e-12)]
    if differing:
        was = ", ".join(f"{k}={trained.get(k)!r}" for k in differing)
        now = ", ".join(f"{k}={in_use[k]!r}" for k in differing)
        raise InputError(f"policy {name} was trained for profile {was} ≠ {now}: "
                         f"retrain with `oring train --profile …`")


def _read_blob(raw: bytes, name: str) -> tuple[dict, dict]:
    """``(metadata, state_dict)`` of a weights file's bytes, or an InputError naming the file."""
    try:
        blob = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types (UnpicklingError, RuntimeError, EOFError...)
        raise InputError(f"{name}: not a readable policy file ({type(err).__name__}); "
                         f"corrupted or not written by `oring train`") from err
    if not isinstance(blob, dict) or not isinstance(blob.get("metadata"), dict) \
            or not isinstance(blob.get("state_dict"), dict):
        raise InputError(f"{name}: not an {POLICY_FORMAT} weights file (no state_dict/metadata)")
    metadata, state_dict = blob["metadata"], blob["state_dict"]
    if metadata.get("format") != POLICY_FORMAT:
        raise InputError(f"{name}: format {metadata.get('format')!r} is not {POLICY_FORMAT!r}")
    missing = [k for k in _REQUIRED_METADATA if k not in metadata]
    if missing:
        raise InputError(f"{name}: metadata lacks {', '.join(missing)}")
    if not all(isinstance(v, torch.Tensor) for v in state_dict.values()):
        raise InputError(f"{name}: state_dict holds non-tensor entries")
    return metadata, state_dict


def _metadata(state_dict: dict, result, profile: DeviceProfile) -> dict:
    """The weights file's metadata (plain str/int/float/bool/list/dict only)."""
    train_config = result.config
    layout, actions = _env_layout()
    return {
        "format": POLICY_FORMAT,
        "algorithm": train_config.algo,
        "dueling": bool(train_config.dueling),
        "hidden_sizes": [int(h) for h in train_config.hidden_sizes],
        "observation_layout": layout,
        "actions": actions,
        "profile": {k: v if isinstance(v, (str, list)) else float(v) for k, v in profile.to_dict().items()},
        "train_config": train_config.to_dict(),
        "seed": int(train_config.seed),
        "env_steps": int(result.env_steps),
        "sha256": _state_dict_sha256(state_dict),
    }


def _env_layout() -> tuple[list[str], list[list[int]]]:
    return [str(x) for x in OBSERVATION_LAYOUT], [[int(v) for v in action] for action in ACTIONS]


def _state_dict_sha256(state_dict: dict) -> str:
    """Digest of names, dtypes, shapes and raw bytes, in name order (same weights → same hex)."""
    digest = hashlib.sha256()
    for name in sorted(state_dict):
        tensor = state_dict[name].detach().cpu().contiguous()
        digest.update(name.encode())
        digest.update(str(tensor.dtype).encode())
        digest.update(str(tuple(tensor.shape)).encode())
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()
