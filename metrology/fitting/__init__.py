"""One cylinder from one cloud: the geometry, the cloud's noise and normals, RANSAC detection,
least-squares refinement and its covariance, coaxial steps, the quality gate, the Cramér–Rao bound,
the residual maps; :func:`metrology.fitting.fit.fit_cylinder` is the entry.
"""
