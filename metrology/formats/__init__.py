"""Parsers of the point-cloud file formats, one module a format; :func:`metrology.io.read_cloud` picks one.

Each parser takes the file's bytes (E57: its path) and returns a :class:`~metrology.formats.raw.RawCloud`
in the file's own units, or raises :class:`~metrology.files.InputError` with one line naming the file.
Cleaning, unit scaling and validation are :mod:`metrology.io`'s.
"""
