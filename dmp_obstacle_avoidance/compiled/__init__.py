"""The compiled control tick (numba ``@njit(cache=True)`` kernels).

``geometry``: shape queries per point; ``coupling``: features and the linear
coupling models; ``tick``: the moving tick (coupling, safety filter, DMP step,
limits); ``packing``: the flat arrays they read; ``runner``: the controller's
adapter. The numpy implementations elsewhere in the package are the
reference these are tested against.
"""
