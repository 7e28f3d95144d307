"""The tasks of :func:`.many.predict_many` on a Ray cluster (the ``ray`` extra).

Each worker is an actor (:class:`Worker`) that holds one Detector, built once, and runs a task
with :func:`.predict.predict`: the same loop, sources and sinks as a run in one process, writing
into the shared ``--out`` tree (a cluster of many machines needs it on a shared file system).
The driver keeps every worker busy with the next task, and reports each result as it comes.  A
worker that dies is restarted once and its task run again (the task's folder is then redone as
its source resumes); a task that fails is reported by name.  ``ray="local"`` starts a Ray for the
run, its node on 127.0.0.1 and without the dashboard, and stops it at the end.
"""

from __future__ import annotations

import logging
import os
import re
import time
from dataclasses import replace
from pathlib import Path

from ..errors import InputError, MissingPackage
from .runs import describe


#: ``--ray``'s addresses: a Ray started for the run, or Ray's address of a running cluster.
ADDRESS = re.compile(r"local|auto|ray://\S+|[\w.-]+:\d+")
ADDRESSES = "local, auto, ray://HOST:PORT or HOST:PORT"


def check_address(address: str) -> None:
    """Refuse a ``--ray`` that is no address of :data:`ADDRESS`."""
    if not ADDRESS.fullmatch(address):
        raise InputError(f"--ray {address}: give {ADDRESSES} (or --ray alone: a Ray started for the run)")


def takes_address(word: str) -> bool:
    """Is the word after a bare ``--ray`` its address?  ``local``, ``auto`` and ``ray://...`` are; ``HOST:PORT`` is
    unless a file or folder has that name; anything else is a source."""
    if word in ("local", "auto") or word.startswith("ray://"):
        return True
    return ADDRESS.fullmatch(word) is not None and not Path(word).exists()


def require() -> None:
    """Refuse ``--ray`` when Ray is not installed (checked without importing it: see :data:`LOOPBACK_ONLY`)."""
    from importlib.util import find_spec

    if find_spec("ray") is None:
        raise MissingPackage("--ray needs Ray; install the ray extra: pip install 'wasr[ray]'")


def _ray():
    require()
    import ray

    return ray


def resources(options, threads: int) -> dict:
    """What a worker asks of the cluster: its CPU threads, and one GPU when its model runs on CUDA."""
    return {"num_cpus": threads, "num_gpus": 1 if options.device.startswith("cuda") else 0}


class Worker:
    """One Detector of ``options`` (:class:`~.many.DetectorOptions`) on ``threads`` CPU threads; :meth:`run`
    predicts a task's spec with it."""

    def __init__(self, options, threads: int):
        import cv2

        cv2.setNumThreads(threads)
        if options.backend == "torch":
            import torch

            torch.set_num_threads(threads)
        self.detector = options.open()

    def ready(self) -> str:
        return self.detector.backend

    def run(self, spec):
        from .predict import predict

        return predict(self.detector, spec)


# Ray's switch for a node that only its own machine reaches (read when Ray is imported, and by the processes it
# starts): the node's address is 127.0.0.1 and every server of it listens there.  ``_node_ip_address="127.0.0.1"``
# does not do it: Ray replaces a loopback address by the machine's.
LOOPBACK_ONLY = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def start(address: str, cpus: int) -> bool:
    """Connect to the cluster at ``address``, or start one of ``cpus`` CPUs on 127.0.0.1 only (``local``), without
    the dashboard; True when started here."""
    before = os.environ.get(LOOPBACK_ONLY)
    if address == "local":
        os.environ[LOOPBACK_ONLY] = "0"
    try:
        ray = _ray()
        if ray.is_initialized():
            return False
        if address != "local":
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
            return False
        ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    finally:
        if before is None:
            os.environ.pop(LOOPBACK_ONLY, None)
        else:
            os.environ[LOOPBACK_ONLY] = before
    if ray.util.get_node_ip_address() != "127.0.0.1":
        ray.shutdown()
        raise InputError(f"--ray local: Ray was imported in this process before wasr could keep its node on "
                         f"127.0.0.1 (set {LOOPBACK_ONLY}=0 before importing it), or call ray.init() yourself first")
    return True


def run_on_ray(tasks: list, options, address: str, workers: int, threads: int, result, report) -> None:
    """Run ``tasks`` (:class:`~.many.Task`) on ``workers`` actors of the cluster at ``address`` with the
    Detector of ``options``; ``result.ready`` set when they hold it, ``report(task, seconds, run=, error=)``
    after each task."""
    if options.backend == "auto":  # one choice for every worker, so that they write the same outputs
        options = replace(options, backend=options.open().backend)
    started = start(address, workers * threads)
    ray = _ray()
    try:
        remote = ray.remote(Worker).options(**resources(options, threads), max_restarts=1, max_task_retries=1)
        pool = [remote.remote(options, threads) for _ in range(min(workers, len(tasks)) or 1)]
        try:
            ray.get([worker.ready.remote() for worker in pool])
        except ray.exceptions.RayActorError as e:
            raise InputError(f"the Ray workers could not open the model {options.model}: {e}") from None
        result.ready = time.perf_counter()
        queue, pending = list(tasks), {}
        while queue or pending:
            while queue and pool:
                worker, task = pool.pop(), queue.pop(0)
                pending[worker.run.remote(task.spec)] = (task, worker, time.perf_counter())
            (done,), _ = ray.wait(list(pending), num_returns=1)
            task, worker, begun = pending.pop(done)
            pool.append(worker)
            try:
                run = ray.get(done)
            except ray.exceptions.RayTaskError as e:
                report(task, time.perf_counter() - begun, error=describe(e.cause))
            except ray.exceptions.RayActorError as e:
                report(task, time.perf_counter() - begun, error=f"its worker died twice ({e.__class__.__name__}); "
                       "a rerun redoes it")
            else:
                report(task, time.perf_counter() - begun, run)
    finally:
        if started:
            ray.shutdown()
