"""DMP.step cost: 3-D, 50 kernels, 1 kHz (JSON lines)."""
import numpy as np
from _common import emit, stats, time_call

from dmp_obstacle_avoidance.dmp import DMP


def main():
    t = np.linspace(0, 1, 1000)
    s = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5
    y = np.outer(s, [0.0, 0.6, 0.1]) + [0.4, -0.3, 0.5]
    dmp = DMP(n_dims=3, n_basis=50).fit(t, y)
    state = dmp.start()
    coupling = np.zeros(3)

    def tick():
        dmp.step(state, 0.001, coupling)
        if state.t > 1.5:
            state.__dict__.update(dmp.start().__dict__)

    emit("dmp_step", n_dims=3, n_basis=50, **stats(time_call(tick, repeats=20000)))


if __name__ == "__main__":
    main()
