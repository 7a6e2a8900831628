"""Batch fan-out on Dask: one task per item (a motion, a recording, a render), on a local
cluster of worker processes on 127.0.0.1 or on an existing scheduler, or in this process when a
cluster would cost more than it saves. Results come back in the items' order, whatever order the
tasks finish in, so any number of workers gives identical figures.

A task that fails on its input (a corrupt recording among good ones) is reported by its index and
name, and the others complete. Ctrl-C cancels the tasks and closes the local cluster.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from otpviz.outputs import OutputError
from otpviz.sidecars import DataError

class SchedulerError(Exception):
    """The Dask scheduler named on the command line cannot be reached (one line)."""


@dataclass(frozen=True)
class Failure:
    index: int  # of the item in the batch
    name: str
    message: str


def input_errors() -> tuple[type[BaseException], ...]:
    """What a task may fail with on its input; anything else is a bug and stops the batch."""
    from otpviz.sources.realsense import SourceError

    return DataError, OutputError, SourceError


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def in_process(workers: int, scheduler: str | None, n_items: int) -> bool:
    """Whether :func:`fan_out` runs the batch in this process, with no cluster."""
    return scheduler is None and (workers <= 1 or n_items <= 1)


def fan_out(
    fn: Callable,
    items: Sequence,
    names: Sequence[str],
    workers: int = 1,
    scheduler: str | None = None,
    on_done: Callable[[int], None] | None = None,
) -> tuple[list, list[Failure]]:
    """``[fn(item) for item in items]`` (None where it failed) and the failures, in the items'
    order; ``on_done(k)`` as item k completes (``names`` label the tasks and the failures).
    ``scheduler``: the address of a running Dask scheduler; else ``workers`` local worker
    processes (1: in this process, no cluster)."""
    if in_process(workers, scheduler, len(items)):
        return _serial(fn, items, names, on_done)
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        with connect(scheduler) as client:
            return _on(client, fn, items, names, on_done)
    # Dask's workers get MALLOC_TRIM_THRESHOLD_=65536 by default, which turns off glibc's dynamic
    # mmap threshold: every image-sized array is then mmapped and page-faulted afresh, and a
    # render ran 1.4x slower in a worker than in this process.
    # Ctrl-C in a terminal is this process's to handle, not the workers' (see quiet_worker)
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                          "distributed.worker.preload": ["otpviz.evaluation.quiet_worker"]}), \
            LocalCluster(n_workers=min(workers, len(items)), threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address=None, silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        return _on(client, fn, items, names, on_done)


def connect(scheduler: str):
    """A Dask client of the scheduler at ``scheduler``; SchedulerError (one line) if none answers."""
    from dask.distributed import Client

    _probe(scheduler)
    try:
        return Client(scheduler, timeout="10s")
    except (OSError, ValueError, TypeError) as exc:
        raise SchedulerError(f"--scheduler {scheduler}: cannot connect ({exc})") from None


def _probe(scheduler: str) -> None:
    """SchedulerError at once if nothing listens at a ``tcp://host:port`` address: Dask would retry
    a refused connection until its 10 s timeout."""
    import socket
    from urllib.parse import urlsplit

    try:
        url = urlsplit(scheduler)
        host, port = url.hostname, url.port
    except ValueError as exc:  # a port out of range
        raise SchedulerError(f"--scheduler {scheduler}: not an address ({exc})") from None
    if url.scheme != "tcp" or host is None or port is None:
        return
    try:
        socket.create_connection((host, port), timeout=5).close()
    except OSError as exc:
        raise SchedulerError(f"--scheduler {scheduler}: cannot connect ({exc.strerror or exc})") from None


def _serial(fn, items, names, on_done):
    results, failures = [], []
    for k, (item, name) in enumerate(zip(items, names)):
        try:
            results.append(fn(item))
        except input_errors() as exc:
            results.append(None)
            failures.append(Failure(k, name, str(exc)))
        if on_done is not None:
            on_done(k)
    return results, failures


def _on(client, fn, items, names, on_done):
    from dask.distributed import as_completed

    futures = client.map(fn, list(items), key=[f"otpviz-{k}-{name}" for k, name in enumerate(names)], pure=False)
    index = {f.key: k for k, f in enumerate(futures)}
    results: list = [None] * len(items)
    failures: dict[int, Failure] = {}
    try:
        for future in as_completed(futures):
            k = index[future.key]
            try:
                results[k] = future.result()
            except input_errors() as exc:
                failures[k] = Failure(k, names[k], str(exc))
            if on_done is not None:
                on_done(k)
    except BaseException:
        client.cancel(futures)
        raise
    return results, [failures[k] for k in sorted(failures)]


#: below this many renders a local cluster's start-up (about 1.5 s with open3d's import) costs
#: more than the second core saves
MIN_RENDERS_FOR_CLUSTER = 4


def render_all(jobs: list, intr, fps: float, seed: int, workers: int | None = None, scheduler: str | None = None,
               on_done: Callable[[int], None] | None = None) -> tuple[int, list[Failure]]:
    """Render the ``(out, motion maker)`` jobs of :func:`otpviz.sources.synthetic.plan_renders`,
    one task each; (frames written, failures). ``workers`` None: every core from
    MIN_RENDERS_FOR_CLUSTER renders on, else this process (whose ray casting uses every core)."""
    from otpviz.sources.synthetic import render_job

    if workers is None:
        workers = default_workers() if len(jobs) >= MIN_RENDERS_FOR_CLUSTER else 1

    # one ray-casting thread per task when the tasks share the cores
    threads = 0 if in_process(workers, scheduler, len(jobs)) else 1
    task = functools.partial(render_job, intr=intr, fps=fps, seed=seed, threads=threads)
    done, failures = fan_out(task, jobs,
                             [p.name for p, _ in jobs], workers, scheduler, on_done)
    return sum(d for d in done if d is not None), failures
