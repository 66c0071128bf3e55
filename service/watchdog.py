"""The runner's watchdog thread: once a second it hands the finished jobs the store refused (a full
or read-only disk) to the writer again, and resubmits the cases whose tasks a lost scheduler took
with it, once the client is connected again (Dask cancels every pending future when its scheduler
goes away). A job that loses its tasks more than max_attempts times fails with the reason."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from .collect import Collector
from .dispatch import Dispatcher
from .running import RunnerState
from .stopping import Stopper
from .writer import Writer

log = logging.getLogger("flexswim.service")


class Watchdog:
    """Watches ``state`` for lost cases and the collector for unwritten jobs; ``resubscribe`` asks
    the (new) scheduler for the progress events again."""

    def __init__(
        self,
        state: RunnerState,
        writer: Writer,
        collector: Collector,
        dispatcher: Dispatcher,
        stopper: Stopper,
        max_attempts: int,
        resubscribe: Callable[[], None],
    ):
        self.state, self.writer, self.collector = state, writer, collector
        self.dispatcher, self.stopper, self.max_attempts = dispatcher, stopper, max_attempts
        self.resubscribe = resubscribe

    def start(self) -> None:
        threading.Thread(target=self._watch, name="flexswim-watchdog", daemon=True).start()

    def _watch(self) -> None:
        state, closing = self.state, self.state.closing
        while not closing.is_set():
            if self.collector.unwritten:
                self.writer.later(self.collector.retry_unwritten)
            if not state.lost.wait(1.0) or closing.is_set():
                continue
            client = state.client
            if client is None or client.status != "running":  # reconnecting: the scheduler is still away
                time.sleep(0.5)
                continue
            state.lost.clear()
            try:
                self.resubscribe()  # the new scheduler knows nothing
            except Exception:  # noqa: BLE001 - progress is cosmetic; results are not
                log.warning("could not subscribe to progress events again")
            with state.lock:
                todo = [(j, st, sorted(st.lost)) for j, st in state.jobs.items() if st.lost]
                for _, st, _ in todo:
                    st.lost.clear()
                    st.resubmits += 1
            for job_id, st, cases in todo:
                if st.resubmits > self.max_attempts:
                    with state.lock:
                        state.jobs.pop(job_id, None)
                    self.stopper.fail_lost(job_id, st)
                    continue
                log.warning("job %s: resubmitting %d case(s) lost with the scheduler", job_id, len(cases))
                with state.lock:
                    for i in cases:  # a late callback of the lost future is ignored from here on
                        st.futures.pop(i, None)
                # Disconnected again: marked lost, and tried once more later.
                self.dispatcher.dispatch([(job_id, st)])
