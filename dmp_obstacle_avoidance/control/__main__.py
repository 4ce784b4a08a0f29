"""``python -m dmp_obstacle_avoidance.control``: compile the control tick's kernels into numba's
on-disk cache (``make`` runs it once, so a node's start-up only loads them)."""
import time

from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.perception.config import PointsConfig


def main() -> int:
    started = time.monotonic()
    controller = ReactiveController()
    controller.enable_points(PointsConfig())  # the cloud self-filter's kernel too
    backend = controller.warm_up()
    print(f"compiled control tick ready ({backend}) in {time.monotonic() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
