"""Independent scenes over several processes or a Ray cluster, results in input order.

Each scene of ``dmp-oa rollout``, ``dmp-oa simulate`` and the avoidance bench is
deterministic on its own (every closed-loop scene starts the IK from ``q_init``),
so running them apart gives the same results as one process. A *worker* is built
once per process by ``make_worker(*worker_args)`` (a controller set-up, or a
simulator with its judge) and then called on one item at a time; what it returns
goes back to the caller, which writes the files (a Ray worker may be on another
machine).

``jobs`` local processes use ``multiprocessing`` (fork: the parent's imports and
numba's compiled kernels come along). ``ray_address`` (``"auto"``, ``"ray://..."``
or ``""`` for a local instance) uses one Ray actor per job; Ray is the optional
extra ``pip install .[ray]``.
"""
from __future__ import annotations

import multiprocessing
from typing import Any, Callable, Iterable, Iterator, Optional, Sequence

_WORKER: Optional[Callable[[Any], Any]] = None


def _init_process(make_worker, worker_args):
    global _WORKER
    _WORKER = make_worker(*worker_args)


def _call(item):
    return _WORKER(item)


class _RayWorker:
    """A Ray actor holding one worker (the body of ``ray.remote`` below)."""

    def __init__(self, make_worker, worker_args):
        self.worker = make_worker(*worker_args)

    def run(self, item):
        return self.worker(item)


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def map_in_order(make_worker: Callable[..., Callable[[Any], Any]], worker_args: Sequence[Any],
                 items: Iterable[Any], jobs: int = 1, ray_address: Optional[str] = None) -> Iterator[Any]:
    """``worker(item)`` for every item, yielded in the items' order as they complete.

    ``jobs <= 1`` without Ray runs in this process. A worker that raises ends the map
    with that exception.
    """
    items = list(items)
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    if ray_address is not None:
        yield from _map_ray(make_worker, worker_args, items, jobs, ray_address)
        return
    if jobs == 1 or len(items) <= 1:
        worker = make_worker(*worker_args)
        for item in items:
            yield worker(item)
        return
    context = multiprocessing.get_context("fork")
    with context.Pool(min(jobs, len(items)), initializer=_init_process,
                      initargs=(make_worker, tuple(worker_args))) as pool:
        yield from pool.imap(_call, items, chunksize=1)


def _map_ray(make_worker, worker_args, items, jobs, address):
    try:
        import ray
        from ray.util import ActorPool
    except ImportError:
        raise RuntimeError("--ray needs the optional extra: pip install .[ray]") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:  # a local instance of our own
            # Ray gives a starting worker 60 s to register and then starts another: on a loaded
            # machine that becomes a loop of restarts; the worker imports are the slow part here
            ray.init(num_cpus=max(jobs, 1), include_dashboard=False, log_to_driver=False,
                     _system_config={"worker_register_timeout_seconds": 600})
    try:
        actor = ray.remote(num_cpus=1)(_RayWorker)
        pool = ActorPool([actor.remote(make_worker, tuple(worker_args)) for _ in range(min(jobs, len(items)) or 1)])
        yield from pool.map(lambda a, item: a.run.remote(item), items)
    finally:
        if started_here:
            ray.shutdown()
