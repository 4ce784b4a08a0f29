"""``python -m dmp_obstacle_avoidance.compiled``: compile the kernels into numba's
on-disk cache (``make`` runs it once, so a node's start-up only loads them)."""
import time

from ..controller import ReactiveController


def main() -> int:
    started = time.monotonic()
    backend = ReactiveController().warm_up()
    print(f"compiled control tick ready ({backend}) in {time.monotonic() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
