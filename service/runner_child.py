"""The job runner process itself (``python -m flexswim.service.runner_process``, started by
:class:`.runner_process.RunnerProcess`): a :class:`.runner.Runner` on the store, acting on the API
process's messages from its stdin and reporting on its stdout, until its stdin ends (the protocol is
described in :mod:`.runner_process`)."""

from __future__ import annotations

import itertools
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from .settings import Settings
from .store import JobStore

if TYPE_CHECKING:
    from .runner import Runner

log = logging.getLogger("flexswim.service")

SETTINGS_ENV = "FLEXSWIM_RUNNER_SETTINGS"  # the settings, as JSON, of the runner process
STATE_INTERVAL = 1.0  # the runner reads the Dask state this often [s]

Say = Callable[[dict[str, Any]], None]  # one message to the API process


def main() -> int:
    """Run the jobs of the store until stdin ends (see :mod:`.runner_process`)."""
    from .runner import Runner

    # The protocol owns the original stdout; anything printed goes to stderr with the logs.
    channel = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s:     runner: %(message)s")
    log.setLevel(logging.INFO)
    # Ctrl-C in a terminal reaches every process of the group: the API process stops this one by
    # closing its stdin, after its own shutdown. SIGTERM is a stop too.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_now)
    settings = Settings(**json.loads(os.environ[SETTINGS_ENV]))
    store = JobStore(settings.db)
    runner = Runner(store, settings)
    lock = threading.Lock()

    def say(message: dict[str, Any]) -> None:
        """One line to the API process (from the message loop and the state thread)."""
        with lock:
            channel.write(json.dumps(message) + "\n")

    try:
        runner.start()
        say({"ready": True, "server": runner.server_id})
        threading.Thread(target=_report_state, args=(runner, say), daemon=True).start()
        _serve_messages(runner, say)
    finally:
        runner.stop()
        store.close()
    return 0


def _stop_now(*_: object) -> None:
    raise SystemExit(0)  # in the main thread, out of whatever it waits for; main's finally stops


def _serve_messages(runner: Runner, say: Say) -> None:
    """Act on the API process's messages until its stdin ends; the jobs to run that arrived together
    are read from the store together (one SELECT)."""
    pending = b""
    while True:
        data = os.read(0, 1 << 16)
        if not data:
            return
        lines = (pending + data).split(b"\n")
        pending = lines.pop()
        # A job already cancelled in the store is not queued any more: it does not run.
        run = [line[2:].decode() for line in lines if line.startswith(b"r ")]
        for attempt in itertools.count():  # held by this runner, they run only if it reads them
            try:
                runner.run_held(run)
                break
            except Exception:  # noqa: BLE001 - a store error: tried again until it answers
                log.exception("reading %d new job(s) from the store; trying again", len(run))
                time.sleep(min(2.0**attempt, 30.0))
        for line in lines:
            if line.startswith(b"x "):
                n, job_id = line[2:].decode().split(" ", 1)
                say({"reply": int(n), "ok": runner.cancel(job_id)})
            elif line.startswith(b"c "):
                runner.cancelled_elsewhere(line[2:].decode())


def _report_state(runner: Runner, say: Say) -> None:
    """Every STATE_INTERVAL s: the Dask state, written when it has changed."""
    last = None
    while True:
        state = {"workers": runner.workers(), "dask": runner.dask_status()}
        if state != last:
            try:
                say(state)
            except (OSError, ValueError):  # the API process is gone: stdin ends too
                return
            last = state
        time.sleep(STATE_INTERVAL)
