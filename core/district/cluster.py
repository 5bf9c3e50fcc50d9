"""The district's jobs on Dask (``dask.distributed``): a ``LocalCluster`` of K single-threaded worker processes
on this machine, or an existing scheduler by address. The only module of ``core`` that imports Dask, and only
when the district command runs.

One task per building (:func:`core.district.job.age_building`, which reports its own failures, so Dask's
retries are for lost workers only: a killed worker's task runs again elsewhere and resumes from the
building's frame cache, up to ``distributed.scheduler.allowed-failures`` deaths). Workers send a progress
event per frame on the topic :data:`TOPIC`. With a remote scheduler the workers must import ``core`` and see
the scenario, the city file and the output folder at the same paths.
"""

from __future__ import annotations

import logging
import os
import queue
import time
from collections.abc import Callable

from ..errors import ProcAgeError
from .job import age_building

TOPIC = "procage-district"
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
"""The local cluster's workers do not sample their stacks every 10 ms for the dashboard's profile: that costs a
job 1.5-2x its time in this process (the sampling thread takes the GIL from numpy's Python glue). Nor do they
start with Dask's ``MALLOC_TRIM_THRESHOLD_=65536``: setting any of glibc's malloc thresholds turns off its
sliding mmap threshold, so every numpy array over 128 KiB is a fresh mmap, page-faulted in and unmapped again
when freed; a job then spent 1.5x its CPU time, most of it in the kernel (20 delft buildings at 0.2 m, 10 frames:
4.0 s against 2.6 s). The environment the client was started with still reaches the workers."""
BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""The variables that set a worker's BLAS threads (Dask's nanny sets them to 1)."""


def blas_threads(workers: int) -> int:
    """BLAS threads of each of ``workers`` local workers: the machine's cores shared out (at least 1). With one
    BLAS thread, one worker on two cores ran the jobs 13 % slower than the plain loop, whose matrix products
    (point transforms) used both cores."""
    return max(1, (os.cpu_count() or 1) // max(int(workers), 1))


NEEDS = "the district command needs Dask: pip install 'dask[distributed]' (bokeh too for the dashboard)"


def dask_task(job: dict) -> dict:
    """What a worker runs: the building's job, with a progress event per frame sent to the client."""
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:  # not in a worker (a synchronous scheduler): no events
        worker = None

    every = float(job.get("progress_interval", 0.0))
    last = [-float("inf")]

    def event(ev: dict) -> None:  # the first and last frame, and the others at most every ``every`` seconds
        now = time.monotonic()
        if worker is not None and (now - last[0] >= every or ev.get("frame") == ev.get("frames")):
            last[0] = now
            worker.log_event(TOPIC, ev)

    return age_building(job, event)


def _import():
    try:
        import distributed
    except ImportError as exc:
        raise ProcAgeError(f"{NEEDS} ({exc})") from None
    return distributed


def _client(distributed, workers: int, scheduler: str | None, dashboard: str | None):
    """``(client, cluster or None)``: a client of ``scheduler``, or of a new LocalCluster of ``workers``."""
    if scheduler:
        try:
            return distributed.Client(scheduler, timeout=30), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise ProcAgeError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from None
    import dask

    # the nannies take these variables from this process's environment before their configuration, and a cluster
    # started before in this process leaves them at 1 there: they are set for the start and put back after
    threads = str(blas_threads(workers))
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARS}
    os.environ.update({k: threads for k in BLAS_THREAD_VARS})
    try:
        with dask.config.set(WORKER_CONFIG):  # the nannies hand this configuration to their workers
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               dashboard_address=dashboard, silence_logs=logging.CRITICAL)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return distributed.Client(cluster), cluster


def run_jobs(jobs: list[dict], workers: int = 1, scheduler: str | None = None, dashboard: str | None = ":8787",
             on_start: Callable[[dict], None] | None = None, on_event: Callable[[dict], None] | None = None,
             on_result: Callable[[dict], None] | None = None, poll: float = 0.2) -> list[dict]:
    """Run ``jobs`` (biggest ``weight`` first) and return their results in the order of ``jobs``.

    ``on_start({"dashboard", "scheduler", "workers"})`` is called once the cluster is up, ``on_event`` with
    each frame's progress event, ``on_result`` with each finished job's result; a task Dask gave up on (its
    workers died too often) becomes a failed result of its building.
    """
    distributed = _import()
    client, cluster = _client(distributed, workers, scheduler, dashboard)
    events: queue.Queue = queue.Queue()
    try:
        info = client.scheduler_info()
        link = client.dashboard_link if dashboard is not None or scheduler else None
        if on_start is not None:
            on_start({"dashboard": link, "scheduler": client.scheduler.address,
                      "workers": len(info.get("workers", {}))})
        client.subscribe_topic(TOPIC, lambda ev: events.put(ev[1] if isinstance(ev, tuple) else ev))
        order = sorted(range(len(jobs)), key=lambda i: -jobs[i].get("weight", 0.0))
        futures = {}
        for rank, i in enumerate(order):
            fut = client.submit(dask_task, jobs[i], key=f"procage-{i}-{jobs[i]['key'][:12]}-{time.time_ns()}",
                                pure=False, retries=0, priority=len(order) - rank)
            futures[fut.key] = (i, fut)
        results: list[dict | None] = [None] * len(jobs)
        done = distributed.as_completed([f for _, f in futures.values()])

        def drain(wait: float = 0.0) -> None:
            """Hand the events received on to ``on_event``; wait up to ``wait`` seconds for the first one."""
            while True:
                try:
                    ev = events.get(timeout=wait) if wait > 0 else events.get_nowait()
                except queue.Empty:
                    return
                wait = 0.0
                if on_event is not None and isinstance(ev, dict):
                    on_event(ev)

        while not done.is_empty():
            batch = done.next_batch(block=False)
            drain()
            for fut in batch:
                i, _ = futures[fut.key]
                if fut.status == "finished":
                    res = fut.result()
                else:
                    try:
                        exc = fut.exception()
                    except BaseException as got:  # noqa: BLE001 - a cancelled future raises here
                        exc = got
                    res = {"id": jobs[i]["id"], "ok": False, "user_error": False,
                           "error": f"the task was lost ({type(exc).__name__}: {exc})"}
                results[i] = res
                if on_result is not None:
                    on_result(res)
            if not batch:
                drain(poll)  # events are handed on as they come, not at the next poll
        drain(poll)
        return [r for r in results if r is not None]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
