"""The contact models' environments by name: each one's Gymnasium id and its ``oring train --env`` value.

Plain strings, importing nothing, so that the command line names its ``--env`` choices at start-up
without loading a model's code; :mod:`planner.model.registry` pairs each id with the rest of its model.
"""

from __future__ import annotations

#: The paper model's environment (SPEC §5).
ENV_ID = "oring/Assembly-v0"
#: The vector (two-axis) model's environment.
ENV_ID_XY = "oring/AssemblyXY-v0"

#: ``oring train --env`` value → the environment it trains in.
TRAIN_ENV_OPTIONS: dict[str, str] = {"paper": ENV_ID, "xy": ENV_ID_XY}
