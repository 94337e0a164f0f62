"""Every way a point cloud enters the program: :func:`metrology.reading.io.read_cloud` and the
:class:`~metrology.reading.io.Cloud` it returns, one parser a format in ``formats``.
"""
