"""``python -m dmp_obstacle_avoidance.control``: compile the control tick's kernels into numba's
on-disk cache (``make`` runs it once, so a node's start-up only loads them)."""
import time

from dmp_obstacle_avoidance.control.controller import ReactiveController


def main() -> int:
    started = time.monotonic()
    backend = ReactiveController().warm_up()
    print(f"compiled control tick ready ({backend}) in {time.monotonic() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
