"""Dask worker plugins of the embedded cluster. This module imports Dask: only the sweep runner's
:func:`.sweep.dask_client` imports it, once it starts a cluster."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

from .priority import lower_priority


class LowPriority(WorkerPlugin):
    """Each embedded worker process lowers its own CPU priority at start-up (replacement workers
    too: a registered plugin runs on every worker that joins), so the process that started the
    cluster (the service's API, a user's shell) stays responsive while every core computes."""

    name = "flexswim-low-priority"

    def setup(self, worker) -> None:
        lower_priority()
