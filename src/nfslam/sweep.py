"""`nfslam compare` on a Dask cluster: one task per (method, sequence) run, on local worker processes
(`--workers N`) or on an existing cluster (`--scheduler ADDRESS`, run directories on a shared filesystem).

Dask's distributed scheduler runs the same code on one machine or many, so there is no process pool of our
own. Each task runs the serial loop's body for one run (`comparison.run_one`): it skips a run that
is already complete (same frames, same configuration), else writes the run directory exactly as a serial
run does. A task that raises is reported with its reason and the others finish; the table is then built
from the run directories, as the serial one is.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from nfslam.comparison import CompareRuns, Selection, run_one
from nfslam.datasets import Sequence
from nfslam.results import Run, run_dir_name


@dataclass(frozen=True)
class Cluster:
    """Where the tasks run: `workers` local processes, or the Dask scheduler at `scheduler`."""

    workers: int = 0
    scheduler: str | None = None

    @property
    def enabled(self) -> bool:
        return self.workers > 0 or bool(self.scheduler)


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep: everything a worker needs, picklable (the sequence carries its paths)."""

    method: str
    sequence: Sequence
    span: tuple[int, int]
    run_dir: Path
    rerun: bool = False
    baseline_config: Path | None = None
    config: str | None = None
    threads: int = 0  # torch threads in the worker; 0: its cores divided by the tasks it runs at once

    @property
    def label(self) -> str:
        return f"{self.method} on {self.sequence.name}"


def execute(task: RunTask) -> str:
    """Run (or reuse) one task's run directory inside a worker (`comparison.run_one`, as the serial loop
    does); "ran" or "reused". Raises what the run raises, so the client sees which task failed and why."""
    import torch

    from nfslam.runconfig import load_run_config
    from nfslam.runner import default_preset

    torch.set_num_threads(task.threads or _worker_threads())
    slam_config = None
    if task.method == "nfslam":
        slam_config = load_run_config(task.config or default_preset(task.sequence))
    return run_one(task.method, task.sequence, task.span, task.run_dir, task.rerun, task.baseline_config, slam_config)


def _worker_threads() -> int:
    """This host's cores divided among the tasks its Dask workers run at once (at least 1): torch
    processes that each take every core slow each other down many times over."""
    from urllib.parse import urlparse

    from distributed import get_worker

    cores = os.cpu_count() or 1
    try:
        worker = get_worker()
    except ValueError:  # not inside a worker
        return cores
    host = urlparse(worker.address).hostname
    workers = worker.client.scheduler_info()["workers"].values()
    sharing = sum(int(w["nthreads"]) for w in workers if w.get("host") == host)
    return max(1, cores // max(1, sharing))


def sweep_tasks(
    selections: list[Selection],
    methods: list[str],
    output: Path,
    rerun: bool = False,
    baseline_config: Path | None = None,
    config: str | None = None,
) -> list[RunTask]:
    """The tasks of a comparison, in the serial loop's order (sequence by sequence, method by method)."""
    return [
        RunTask(m, seq, span, output / run_dir_name(seq, m), rerun, baseline_config, config)
        for seq, span in selections
        for m in methods
    ]


def run_on_dask(
    tasks: list[RunTask], cluster: Cluster, on_done: Callable[[str, str], None] | None = None
) -> CompareRuns:
    """Every task submitted at once; results gathered as they finish (`on_done(label, outcome)` for each,
    outcome "ran", "reused" or "failed"). A failed task's reason is kept in `failed`; the others complete."""
    from distributed import as_completed

    out = CompareRuns()
    with _client(cluster) as client:
        futures = {client.submit(execute, t, key=f"nfslam-{t.method}-{t.sequence.name}-{id(t)}"): t for t in tasks}
        for future in as_completed(futures):
            task = futures[future]
            try:
                outcome = future.result()
            except Exception as error:  # noqa: BLE001 - any failure of a run is that task's, not the sweep's
                out.failed[task.label] = f"{type(error).__name__}: {error}"
                outcome = "failed"
            else:
                (out.ran if outcome == "ran" else out.reused).append(task.label)
                out.runs[(task.method, task.sequence.name)] = Run.load(task.run_dir)
            if on_done is not None:
                on_done(task.label, outcome)
    order = {(t.method, t.sequence.name): i for i, t in enumerate(tasks)}
    out.runs = dict(sorted(out.runs.items(), key=lambda kv: order[kv[0]]))
    return out


@contextlib.contextmanager
def _client(cluster: Cluster) -> Iterator:
    """A Dask client on the scheduler at `cluster.scheduler`, or on a local cluster of `cluster.workers`
    processes (one task at a time each, no dashboard) torn down at the end. Its workers log nothing: a
    failed task is reported once, by `run_on_dask`, not also as a worker's traceback."""
    from distributed import Client, LocalCluster

    if cluster.scheduler:
        with Client(cluster.scheduler, timeout="30s") as client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=cluster.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,
        ) as local,
        Client(local) as client,
    ):
        yield client
