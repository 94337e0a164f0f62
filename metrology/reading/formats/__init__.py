"""Parsers of the point-cloud file formats, one module a format;
:func:`metrology.reading.io.read_cloud` picks one.

Each parser takes the file's bytes (E57: its path) and returns a
:class:`~metrology.reading.formats.raw.RawCloud` in the file's own units, or raises
:class:`~metrology.foundation.files.InputError` with one line naming the file.
Cleaning, unit scaling and validation are :mod:`metrology.reading.io`'s.
"""
