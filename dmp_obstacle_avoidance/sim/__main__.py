"""``python -m dmp_obstacle_avoidance.sim``: compile the simulator's numba kernels
(IK step, torque saturation, the links' clearance) into numba's on-disk cache;
``make`` runs it once."""
import time

from dmp_obstacle_avoidance.sim.simulator import ArmSimulator


def main() -> int:
    started = time.monotonic()
    sim = ArmSimulator()  # settles the IK (compiles it) and checks the dynamics
    sim.command(sim.state().ee_position, [0.0, 0.0, 0.0])
    sim.step()
    sim.close()
    print(f"simulator kernels ready in {time.monotonic() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
