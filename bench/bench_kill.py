"""A peer SIGKILLed mid-movement, run after run (JSON lines): does the surviving
controller keep ticking?

Each run is the whole-system kill test's: iiwa_sim, dmp_controller and
obstacle_scenario as processes (``DemoSystem``, ``sphere_mid_motion``), the
simulator SIGKILLed 0.3 s into the scenario, then recorded until the controller
reports itself paused at rest (at most 10 s).

* ``kill_run``: per run, the controller's own longest tick period of the
  movement (``period_max_ms`` from its status: the node measures it, not this
  recorder) just before the kill and 1 s after it (``..._after_kill`` is set
  when it grew: the longest period came after the kill), whether it paused
  at rest, and the longest gap between two of its status messages as
  received here after the kill.
* ``kill_runs``: the summary, runs whose longest period after the kill is over
  100 ms counted.

``--hog`` keeps two busy loops at the same priority running through all runs.
``--gdb-on-stall`` attaches gdb to the controller when its status goes quiet
for 300 ms after the kill and writes every thread's stack to
``--out/stall_<run>.txt``: where a stall sits.

Run: ``.venv/bin/python bench/bench_kill.py [--runs 50] [--hog] [--gdb-on-stall]``.
"""
import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _common import emit

from dmp_obstacle_avoidance.tools.system_run import ANALYSED_TOPICS, DemoSystem

BENCH_DOMAIN = 230   # above the test suite's domains (20-219): a suite may run beside the bench


def _values(msg) -> dict:
    return {kv.key: kv.value for kv in msg.values}


def _watch_for_stall(system, pid: int, killed_ns: int, out: Path, run: int, stop: threading.Event):
    while not stop.wait(0.02):
        quiet = time.monotonic_ns() - max(system.recorder.newest("/status"), killed_ns)
        if quiet > 0.3e9:
            trace = subprocess.run(["gdb", "-p", str(pid), "-batch", "-nx", "-ex", "set pagination off",
                                    "-ex", "thread apply all bt"], capture_output=True, text=True, timeout=120)
            (out / f"stall_{run}.txt").write_text(trace.stdout + trace.stderr)
            return


def kill_run(run: int, log_dir: Path, gdb_out: Path = None) -> dict:
    with DemoSystem("sphere_mid_motion", "learnt", log_dir=log_dir / str(run), domain=BENCH_DOMAIN,
                    topics=ANALYSED_TOPICS) as system:
        system.wait_ready({"/ee_state": "iiwa_sim", "/status": "dmp_controller", "/iiwa_sim/status": "iiwa_sim"})
        system.start_scenario()
        if not system.spin_until(lambda: system.scenario_time() >= 0.3, 60.0):
            raise RuntimeError("the scenario did not start")
        killed = time.monotonic_ns()
        system.supervisor.kill("iiwa_sim")
        stop = threading.Event()
        watcher = None
        if gdb_out is not None:
            pid = system.supervisor.children["dmp_controller"].process.pid
            watcher = threading.Thread(target=_watch_for_stall, args=(system, pid, killed, gdb_out, run, stop))
            watcher.start()

        def paused_at_rest():
            msg = system.recorder.latest("/status")
            v = _values(msg) if msg is not None else {}
            return v.get("mode") == "paused" and v.get("at_rest") == "true" and \
                system.recorder.newest("/status") > killed + 1e9
        held = system.spin_until(paused_at_rest, 10.0)
        stop.set()
        if watcher is not None:
            watcher.join()
        statuses = list(system.recorder.decoded("/status"))
        before = [_values(m) for t, m in statuses if t * 1e9 < killed]
        after = [_values(m) for t, m in statuses if t * 1e9 >= killed + 1e9]
        stamps = [t for t, _ in statuses if t * 1e9 >= killed]
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        period_before = float(before[-1]["period_max_ms"]) if before else 0.0
        period_after = float(after[-1]["period_max_ms"]) if after else float("inf")
        # the movement's longest period only grows: when it grew after the kill, the kill caused it
        return {"run": run, "paused_at_rest": bool(held),
                "period_max_ms_before_kill": period_before, "period_max_ms": period_after,
                "period_max_ms_after_kill": period_after if period_after > period_before else None,
                "status_gap_max_ms": round(1000 * max(gaps), 1) if gaps else None}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--hog", action="store_true", help="two busy loops through all runs")
    parser.add_argument("--gdb-on-stall", action="store_true")
    parser.add_argument("--out", default=None, help="where logs and stall traces go (default: a temp dir)")
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_kill_"))
    out.mkdir(parents=True, exist_ok=True)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2 if args.hog else 0)]
    periods = []
    try:
        for run in range(args.runs):
            result = kill_run(run, out / "logs", out if args.gdb_on_stall else None)
            emit("kill_run", load="hog" if args.hog else "idle", **result)
            periods.append(result["period_max_ms_after_kill"] or 0.0)
    finally:
        for hog in hogs:
            hog.kill()
    emit("kill_runs", load="hog" if args.hog else "idle", runs=len(periods),
         period_max_ms_after_kill=max(periods), runs_over_100ms_after_kill=sum(p > 100 for p in periods),
         out=str(out))


if __name__ == "__main__":
    main()
