"""The checker everything else trusts (``paper``, ``vector``: every state re-derived, then judged) and
P(damage) over the O-ring strength and the pose's measurement uncertainty (``verdict``).
"""
