"""Pure numerics of the topological analysis: functions on numpy arrays.

Nothing in this package imports the GA, the archive or any I/O; it serves any
data set of evaluated points.
"""
