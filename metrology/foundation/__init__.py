"""The foundation under both packages: the one input error and guarded read, every write
(``files``), the rounding of written numbers (``numbers``), and the device profile, the one home of the
device's numbers (``profile``). It imports nothing else of ours.
"""
