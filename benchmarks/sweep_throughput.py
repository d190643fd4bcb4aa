"""Sweep throughput (issue 14, Must-show 3): 1,000 manoeuvres on Dask with 2 worker processes against 1,
and against ``simulate_batch`` on 2 threads, in interleaved turns of one run; the per-task overhead;
and where the CPU time goes.

The manoeuvre is the paper's experiment (:mod:`flexarm.experiment`: its arm, bang–bang torques, 1.2 s
at rtol 1e-8, 200 Hz), the payload mass drawn uniformly from [0, 0.2] kg, the output its peak tip
deflections. Each Dask configuration runs the same :func:`flexarm.sweep`, chunks of ``--chunk`` runs
(one ``simulate_batch`` call each), on the LocalCluster a sweep starts by default
(:func:`flexarm.sweep.local_cluster`), started and warmed up (every worker has loaded the model)
before the clock starts; every timing includes the plan (the runs' descriptions) and the gathering.
``simulate_batch`` gets the same runs' Robots (their parameters computed serially in the calling
thread, as simulate_batch does; the sweep computes them on the workers), with cold caches.

Turns: the three configurations one after the other, ``--turns`` times; the table gives the median
of each. Wall times need a quiet machine; the CPU times (of every thread of the client process, which
also hosts the scheduler and the nannies, and of the worker processes) hold under load too: "runs"
is the CPU of each worker's busiest thread (the one running the tasks), "client" the calling
thread (plan, tables), "scheduler" the client process's other threads (scheduler, nannies,
comms), "workers' loops" the workers' other threads (event loop, heartbeats, transfers). The CPU
bound of the ratio: (CPU of the 1-worker sweep's busiest process) / (all CPU of the 2-worker sweep
/ 2), what two free cores would give. The per-task overhead: ``--overhead-tasks`` runs of 1 ms each,
one per task against all in one task, on the 1-worker cluster; (difference) / (tasks - 1), in wall
and in CPU time of all processes (and of each part).

Run: ``.venv/bin/python benchmarks/sweep_throughput.py [--runs 1000] [--chunk 50] [--turns 3] [--json FILE]``
(about 4 min on a quiet 2-core machine).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import threading
import time

import numpy as np

import flexarm
from flexarm import experiment, modal_integrals, modes
from flexarm.compiled_integrator import simulate_batch
from flexarm.sweep import BangBang, Uniform, local_cluster, plan, run_chunk, sweep

OPTIONS = {"output_rate": experiment.RATE, "rtol": experiment.RTOL}
TORQUE = BangBang(experiment.PEAKS, experiment.SWITCH_TIMES)
PARTS = ("runs", "client", "scheduler", "workers' loops")


def cpu_of(process) -> tuple:
    """CPU seconds (user + system) of a psutil Process, threads that have ended included, and of its
    live threads by thread id."""
    times = process.cpu_times()
    return times.user + times.system, {t.id: t.user_time + t.system_time for t in process.threads()}


class CpuMeter:
    """CPU time of the client process (calling thread, other threads) and of worker processes."""

    def __init__(self, workers=()):
        import psutil

        self.me, self.workers = psutil.Process(), [psutil.Process(pid) for pid in workers]
        self.main = threading.get_native_id()

    def snapshot(self):
        return cpu_of(self.me), [cpu_of(w) for w in self.workers]

    def parts(self, before, after) -> dict:
        """CPU seconds between two snapshots, by :data:`PARTS`; a worker's busiest thread is the one
        that ran its tasks."""
        mine = after[0][0] - before[0][0]
        if not self.workers:            # simulate_batch: its (ended) threads are the client process's
            return {"runs": mine, "client": 0.0, "scheduler": 0.0, "workers' loops": 0.0, "total": mine,
                    "busiest_process": mine}
        client = after[0][1].get(self.main, 0.0) - before[0][1].get(self.main, 0.0)
        totals, busiest = [], []
        for (total_0, threads_0), (total_1, threads_1) in zip(before[1], after[1]):
            totals.append(total_1 - total_0)
            busiest.append(max((t - threads_0.get(tid, 0.0) for tid, t in threads_1.items()), default=0.0))
        parts = dict(zip(PARTS, (sum(busiest), client, mine - client, sum(totals) - sum(busiest))))
        parts["total"] = sum(parts.values())
        parts["busiest_process"] = max(totals + [mine])
        return parts

    def measure(self, function):
        """(wall seconds, CPU parts, value) of function()."""
        before, start = self.snapshot(), time.perf_counter()
        value = function()
        wall, after = time.perf_counter() - start, self.snapshot()
        return wall, self.parts(before, after), value


def warm_up(client, robot, build_dir):
    """Every worker loads the model and runs one short chunk (run_chunk on each, not a scheduled task)."""
    chunk = plan(robot, TORQUE, 0.05, random={"payload.mass": Uniform(0.0, 0.2)}, n_samples=1, build_dir=build_dir,
                 **OPTIONS)[0][0]
    client.run(run_chunk, chunk)


def dask_turn(robot, workers, arguments, build_dir, overhead_tasks):
    """One sweep on a fresh LocalCluster of `workers` processes: (wall, CPU parts, table, overhead)."""
    import distributed

    with local_cluster(workers) as cluster, distributed.Client(cluster) as client:
        warm_up(client, robot, build_dir)
        meter = CpuMeter(client.run(os.getpid).values())
        wall, cpu, table = meter.measure(
            lambda: sweep(robot, TORQUE, experiment.T_FINAL, **arguments, scheduler=client))
        overhead = task_overhead(robot, client, meter, build_dir, overhead_tasks) if overhead_tasks else None
    return wall, cpu, table, overhead


def task_overhead(robot, client, meter, build_dir, tasks: int) -> dict:
    """Milliseconds per task beyond its runs (wall, and CPU of all processes): `tasks` 1 ms runs one
    per task, less all in one task."""
    arguments = dict(random={"payload.mass": Uniform(0.0, 0.2)}, n_samples=tasks, build_dir=build_dir,
                     scheduler=client, output_rate=1000.0)
    one_each = meter.measure(lambda: sweep(robot, TORQUE, 1e-3, chunk_size=1, **arguments))
    all_in_one = meter.measure(lambda: sweep(robot, TORQUE, 1e-3, chunk_size=tasks, **arguments))
    per_task = lambda a, b: 1e3 * (a - b) / (tasks - 1)
    return {"wall_ms": per_task(one_each[0], all_in_one[0]),
            "cpu_ms": {part: per_task(one_each[1][part], all_in_one[1][part]) for part in (*PARTS, "total")}}


def batch_turn(robot, runs, build_dir):
    """simulate_batch of the same runs on 2 threads, caches emptied first: (wall, CPU parts)."""
    chunks = plan(robot, TORQUE, experiment.T_FINAL, **runs)[0]
    robots = [r for c in chunks for r in c.robots]
    model = flexarm.build(robot, build_dir=build_dir)
    modes._solved_modes.cache_clear()
    modal_integrals._cached_integrals.cache_clear()
    wall, cpu, _ = CpuMeter().measure(lambda: simulate_batch(
        model, robots, TORQUE.make(model), experiment.T_FINAL, threads=2, **OPTIONS))
    return wall, cpu


def measure(runs: int = 1000, chunk: int = 25, turns: int = 3, overhead_tasks: int = 100, build_dir=None) -> dict:
    """Median wall and CPU times of the three configurations over interleaved turns; the overhead."""
    build_dir = build_dir or os.path.join(tempfile.gettempdir(), "flexarm-sweep-bench")
    robot = experiment.paper_robot()
    flexarm.build(robot, build_dir=build_dir)
    sampled = dict(random={"payload.mass": Uniform(0.0, 0.2)}, n_samples=runs, seed=14, build_dir=build_dir,
                   **OPTIONS)
    arguments = {**sampled, "chunk_size": chunk}
    samples = {name: [] for name in ("dask_1", "dask_2", "batch_2_threads")}
    tables, overheads, loads = {}, [], [os.getloadavg()]
    for turn in range(turns):
        for workers in (1, 2):
            wall, cpu, tables[workers], overhead = dask_turn(robot, workers, arguments, build_dir,
                                                             overhead_tasks if workers == 1 and turn == 0 else 0)
            samples[f"dask_{workers}"].append((wall, cpu))
            overheads += [overhead] if overhead else []
        samples["batch_2_threads"].append(batch_turn(robot, sampled, build_dir))
        loads.append(os.getloadavg())
    median = lambda values: statistics.median(values)
    seconds = {name: median([w for w, _ in s]) for name, s in samples.items()}
    cpu = {name: {part: median([c[part] for _, c in s]) for part in s[0][1]} for name, s in samples.items()}
    same = all(np.array_equal(tables[1][c], tables[2][c]) for c in tables[1].columns if c != "error")
    return {"runs": runs, "chunk": chunk, "tasks": -(-runs // chunk), "turns": turns, "seconds": seconds,
            "wall_samples": {name: [w for w, _ in s] for name, s in samples.items()}, "cpu_seconds": cpu,
            "ratio_2_vs_1_workers": seconds["dask_1"] / seconds["dask_2"],
            "cpu_bound_ratio_2_vs_1_workers": cpu["dask_1"]["busiest_process"] / (cpu["dask_2"]["total"] / 2),
            "ratio_2_workers_vs_batch_2_threads": seconds["batch_2_threads"] / seconds["dask_2"],
            "task_overhead": overheads[0] if overheads else None, "identical_1_and_2_workers": same,
            "load_average": loads, "cores": os.cpu_count(), "machine": platform.processor() or platform.machine(),
            "python": platform.python_version()}


def markdown(r: dict) -> str:
    s, c = r["seconds"], r["cpu_seconds"]
    met = "MET" if r["ratio_2_vs_1_workers"] >= 1.8 else "MISSED"
    loads = "; ".join(", ".join(f"{v:.1f}" for v in load) for load in (r["load_average"][0], r["load_average"][-1]))
    overhead = r["task_overhead"]
    rows = (("Dask, 1 worker process", "dask_1"), ("Dask, 2 worker processes", "dask_2"),
            ("simulate_batch, 2 threads", "batch_2_threads"))
    return (f"| configuration | wall [s] | runs/s | CPU all [s] | runs | client | scheduler | workers' loops |\n"
            f"|---|---:|---:|---:|---:|---:|---:|---:|\n"
            + "".join(f"| {name} | {s[key]:.2f} | {r['runs'] / s[key]:.1f} | {c[key]['total']:.2f} | "
                      + " | ".join(f"{c[key][part]:.2f}" for part in PARTS) + " |\n" for name, key in rows)
            + f"\n{r['runs']} manoeuvres in {r['tasks']} tasks of {r['chunk']} runs; medians of {r['turns']} "
              f"interleaved turns. 2 workers / 1 worker: wall {r['ratio_2_vs_1_workers']:.2f} (target >= 1.8: "
              f"**{met}**), CPU bound {r['cpu_bound_ratio_2_vs_1_workers']:.2f}; simulate_batch on 2 threads / "
              f"2 workers: {r['ratio_2_workers_vs_batch_2_threads']:.2f}. Per-task overhead: "
              + (f"{overhead['wall_ms']:.1f} ms wall, {overhead['cpu_ms']['total']:.1f} ms CPU ("
                 + ", ".join(f"{part} {overhead['cpu_ms'][part]:.1f}" for part in PARTS) + ")"
                 if overhead else "not measured")
              + f". 1 and 2 workers bit-identical: {r['identical_1_and_2_workers']}. Load average (1, 5, 15 min) "
              f"at the start; at the end: {loads}, {r['cores']} cores, Python {r['python']}.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--chunk", type=int, default=50)
    parser.add_argument("--turns", type=int, default=3)
    parser.add_argument("--overhead-tasks", type=int, default=100)
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args()
    result = measure(args.runs, args.chunk, args.turns, args.overhead_tasks)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    print(markdown(result))


if __name__ == "__main__":
    main()
