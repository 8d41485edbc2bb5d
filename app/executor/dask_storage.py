"""The shared-storage gate of a Dask run: a worker plugin that keeps a run's tasks on the
workers that see its dataset, including workers that join the cluster during the run.

At the start of a run :mod:`app.executor` writes a probe file in each shared folder
and checks that every worker reads it (a worker that cannot stops the run, naming it).
The probe files then stay until the run ends, and :class:`SharedStorageGate` is
registered with the scheduler: Dask runs its ``setup`` on every worker there now and on
every worker that joins later. A worker that reads the probe files gets the run's
resource (one unit per thread); the run's tasks each ask for one unit, so the scheduler
gives them only to such workers. A worker that joins later and cannot see the dataset
takes none of them: it logs why, and the run goes on on the others.

Imported only when Dask is used (it imports ``distributed``; the ``dask`` extra).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from distributed import WorkerPlugin

from .probe import read_probe

__all__ = ["SharedStorageGate"]

#: A child of Dask's worker logger, so the worker prints it as its own messages.
log = logging.getLogger("distributed.worker.glassrecon")


class SharedStorageGate(WorkerPlugin):
    """Give ``resource`` (one unit per thread) to each worker that reads every probe file.

    folders: ``[(folder, probe file name, token, writable)]`` as
    :func:`app.executor.probe.read_probe` takes them; resource: the run's resource name.
    """

    def __init__(self, folders: list[tuple[str, str, str, bool]], resource: str) -> None:
        self.folders = folders
        self.resource = resource

    async def setup(self, worker: Any) -> None:
        problems = await asyncio.to_thread(read_probe, self.folders)
        if problems:
            log.warning("glassrecon: this worker takes no task of this run: %s; the dataset "
                        "must be on storage every worker sees, at the same path (docs/scale.md)",
                        problems[0])
            return
        await worker.set_resources(**{self.resource: float(worker.state.nthreads)})

    async def teardown(self, worker: Any) -> None:
        if self.resource in worker.state.total_resources:
            await worker.set_resources(**{self.resource: 0.0})
