"""The Gymnasium environments over :mod:`planner.model`'s step rules: ``oring/Assembly-v0`` (paper model)
and ``oring/AssemblyXY-v0`` (vector model), each with its VectorEnv twin, and what training needs to know
of each (``spec``).
"""
