"""Planned paths: the states an action sequence visits (``paper``, ``vector``), the approach made direct
(``straighten``), and the documents a checked path becomes (path.json, the moves CSV).
"""
