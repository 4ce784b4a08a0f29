"""The compiled control tick (numba ``@njit(cache=True)`` kernels).

``geometry``: shape queries per point; ``coupling``: features and the linear
coupling models; ``barrier``: the collision barrier; ``tick``: the moving tick
(coupling, safety filter, DMP step, limits, barrier); ``packing``: the flat
arrays they read; ``runner``: the controller's adapter. The numpy
implementations elsewhere in the package are the reference these are tested
against.

numba's on-disk cache keys each kernel on its own file only: a kernel whose
callee in another file changed would load stale machine code. So the cache
is dropped whenever any source of this folder changes (a digest beside it).
"""
import hashlib
from pathlib import Path


def _drop_stale_kernels():
    here = Path(__file__).resolve().parent
    digest = hashlib.sha1(b"".join(p.read_bytes() for p in sorted(here.glob("*.py")))).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "kernels.sha1"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        for stale in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            stale.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass  # a read-only install: numba falls back to compiling in memory


_drop_stale_kernels()
