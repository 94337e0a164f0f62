"""Planning a pose: the front door :func:`planner.planning.front.plan_pose`, the pose it starts from
(``measured_pose``), the table of contact models (``models``), each model's planner (``paper``,
``vector``), the exact oracle and the baselines.
"""
