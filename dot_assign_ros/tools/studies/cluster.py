# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Where a study runs: a Dask cluster (local worker processes or a scheduler's), in batches."""

from __future__ import annotations

import logging
import uuid

from distributed import WorkerPlugin
from tqdm import tqdm

from .spec import run_batch, StudyTask

__all__ = ['batches', 'StudyWorkerSetup', 'StudyCluster', 'StudyError']


def batches(tasks, workers: int, max_size: int = 8) -> list:
    """Split ``tasks`` (in order) into consecutive batches of decreasing size.

    A batch holds about 1/(4·workers) of the runs still left, between 1 and
    ``max_size``: early batches amortize the scheduler's per-task cost, the last
    ones are single runs so that no worker idles at the end while another finishes
    a long batch (guided self-scheduling).
    """
    tasks, out, start = list(tasks), [], 0
    while start < len(tasks):
        size = max(1, min(max_size, (len(tasks) - start) // (4 * max(workers, 1))))
        out.append(tasks[start:start + size])
        start += size
    return out


class StudyWorkerSetup(WorkerPlugin):
    """Every worker process of the cluster, present and future, set up to compute.

    * The core imported, which pins one BLAS thread (``dot_assign_ros.core``), before
      any task runs.
    * No statistical profiler, and the event loop's health tick, system monitor and
      memory monitor every 1–2 s instead of 20, 500 and 100 ms: the profiler walks the
      task thread's stack every 10 ms, and each of these wake-ups takes the GIL from the
      task. With Dask's defaults the study's runs took 1.2–1.4x as long in a worker as
      in a plain process. They feed the dashboard's profile and plots, the
      blocked-loop warnings and the memory limits (a study sets none).

    The scheduler keeps the plugin and sets it up on workers that join (or restart) later.
    """

    name = 'dot-assign-study-worker'
    #: The worker's periodic callbacks slowed down (ms; Dask's defaults 20, 500 and 100).
    PERIODS_MS = {'tick': 1000.0, 'monitor': 2000.0, 'memory_monitor': 1000.0}

    def setup(self, worker):
        import dot_assign_ros.core  # noqa: F401
        callbacks = getattr(worker, 'periodic_callbacks', {})
        for name in ('profile', 'profile-cycle'):
            if name in callbacks:
                callbacks[name].stop()
        for name, period in self.PERIODS_MS.items():
            if name in callbacks:
                callbacks[name].callback_time = period


class StudyCluster:
    """A dask.distributed client for a study, as a context manager.

    ``scheduler`` (``tcp://host:port``) uses that existing cluster; otherwise a
    ``LocalCluster`` of ``workers`` processes on 127.0.0.1 is started (and stopped
    on exit); ``workers`` = 1 runs the tasks in one thread of this process.
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None,
                 connect_timeout: float = 30.0, start_timeout: float = 120.0):
        self.workers = workers
        self.scheduler = scheduler
        self.connect_timeout = connect_timeout
        self.start_timeout = start_timeout
        self.client = None
        self._cluster = None

    def __enter__(self):
        from distributed import Client, LocalCluster
        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout=self.connect_timeout)
            except OSError as err:
                raise StudyError(f'cannot reach the Dask scheduler at {self.scheduler!r}: '
                                 f'{err}') from None
        else:
            # workers = 1: a worker thread in this process; else spawned worker processes
            # (no inherited ROS contexts or locks). Everything, the scheduler's HTTP routes
            # too, listens on loopback only.
            in_process = self.workers == 1
            # Started without workers and scaled up at once: the worker processes start
            # (about 3 s for two) while this process builds the study's tasks;
            # run() waits for the first of them.
            self._cluster = LocalCluster(
                n_workers=0, threads_per_worker=1, processes=not in_process,
                host='127.0.0.1', protocol='tcp://', dashboard_address=None,
                scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
                silence_logs=logging.ERROR)
            self._cluster.scale(self.workers)
            self.client = Client(self._cluster)
        if self.scheduler or self.workers > 1:
            self.client.register_plugin(StudyWorkerSetup(), name=StudyWorkerSetup.name)
        return self

    def __exit__(self, *exc):
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        return False

    @property
    def description(self) -> str:
        if self.scheduler:
            return f'scheduler {self.scheduler}'
        return f'LocalCluster of {self.workers} worker{"s" * (self.workers > 1)}'

    def worker_count(self) -> int:
        """Workers connected now."""
        return len(self.client.scheduler_info(n_workers=-1)['workers'])

    def _wait_for_a_worker(self) -> None:
        """A LocalCluster's workers may still be starting: wait for one.

        A worker that cannot start is an error here, not a study that never ends; an
        existing cluster may get its workers later (adaptive), so it is not waited on.
        """
        if self._cluster is None:
            return
        try:
            self.client.wait_for_workers(1, timeout=self.start_timeout)
        except TimeoutError:
            raise StudyError(f'no worker of the LocalCluster started in '
                             f'{self.start_timeout:g} s') from None

    def run(self, specs, progress: bool = False, desc: str = 'study') -> list:
        """Outputs of :func:`run_task` for every :class:`RunSpec`, in completion order.

        Each batch's scenarios are built here and shipped with it, batch by batch, so
        that the workers start on the first while the rest are built.
        """
        from distributed import as_completed
        prefix = f'dot-assign-study-{uuid.uuid4().hex[:8]}'
        specs = list(specs)
        workers = self.workers if self._cluster is not None else max(1, self.worker_count())
        # Submitted in order; the scheduler runs earlier submissions first.
        futures = [self.client.submit(run_batch, [StudyTask(s, s.scenario()) for s in batch],
                                      key=f'{prefix}-{index}', pure=False)
                   for index, batch in enumerate(batches(specs, workers))]
        self._wait_for_a_worker()
        outputs = []
        try:
            with tqdm(total=len(specs), desc=desc, unit='run', disable=not progress,
                      dynamic_ncols=True) as bar:
                for future in as_completed(futures):
                    done = future.result()
                    outputs += done
                    future.release()
                    bar.update(len(done))
        finally:
            self.client.cancel(futures)
        return outputs


class StudyError(RuntimeError):
    """A study that cannot run (e.g. no scheduler at the given address)."""
