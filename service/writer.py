"""The runner's writer thread: the one thread that writes results and progress to the store, fits
sweeps and draws figures, so that none of it runs on the Dask client's event loop (or holds up a
heartbeat)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

log = logging.getLogger("flexswim.service")


class Writer:
    """A one-thread executor whose tasks log their failures instead of losing them."""

    def __init__(self, closing: threading.Event):
        self._closing = closing  # set: nothing more is taken (the jobs are rerun at the next start)
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="flexswim-store")

    def later(self, fn: Callable[..., object], *args: Any) -> None:
        """Run fn(*args) on the writer thread, logging failures."""

        def guarded() -> None:
            try:
                fn(*args)
            except Exception:  # noqa: BLE001 - a store error must be seen, and must not stop the thread
                log.exception("writer: %s%s", getattr(fn, "__name__", fn), args[:2])

        if not self._closing.is_set():
            try:
                self._pool.submit(guarded)
            except RuntimeError:  # shut down meanwhile: the job is rerun at the next start
                pass

    def submit(self, fn: Callable[[], object]) -> Future[object]:
        """Run fn() on the writer thread, unguarded: its future (to wait until the thread has done what
        was handed to it before)."""
        return self._pool.submit(fn)

    def shutdown(self) -> None:
        """Finish what was handed over, then end the thread."""
        self._pool.shutdown(wait=True)
