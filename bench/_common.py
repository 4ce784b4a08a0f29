"""Helpers shared by the bench scripts: timing and JSON-lines output."""
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def time_call(fn, repeats=2000, warmup=200):
    """Per-call wall times in microseconds (list)."""
    for _ in range(warmup):
        fn()
    samples = np.empty(repeats)
    clock = time.perf_counter
    for i in range(repeats):
        start = clock()
        fn()
        samples[i] = clock() - start
    return samples * 1e6


def ticker(controller, dt=0.001):
    """One tick of ``controller`` per call at ``dt``, an ideal arm reporting the setpoint back."""
    clock = {"t": 0.0}

    def tick():
        clock["t"] += dt
        sp = controller.tick(clock["t"], dt)
        controller.update_measurement(sp.position, sp.velocity, clock["t"])
    return tick


def emit(bench, **fields):
    """Print one JSON line with the machine context."""
    record = {"bench": bench, **fields, "python": platform.python_version(),
              "cpus": os.cpu_count()}
    print(json.dumps(record, default=float), flush=True)


def stats(samples_us):
    return {"median_us": round(float(np.median(samples_us)), 2),
            "p99_us": round(float(np.percentile(samples_us, 99)), 2),
            "n": int(len(samples_us))}
