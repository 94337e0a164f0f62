"""The physics of the assembly, plain numpy (no Gymnasium, no torch): each contact model's step rule,
deviation and observation (``paper``, ``vector``), the contact geometry, the O-ring damage model and the
square's symmetry of the two-axis actuator.
"""
