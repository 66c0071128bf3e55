"""The job runner in a process of its own (settings ``runner = "process"``, the default).

The API process then only accepts, stores and reads jobs; everything else a job costs (the Dask
client and, embedded, the scheduler, handing cases to Dask, collecting results, fitting sweeps,
drawing figures) is done by a child process, so that neither slows the other's requests
(docs/BENCHMARKS.md, "the runner in its own process"). The two share the job store and talk over
the child's standard streams:

- API -> runner (its stdin, one line each): ``r <job id>`` (that job was created claimed by the
  runner, as a job submitted through a server is: run it); ``x <n> <job id>`` (cancel that job, as
  the inline runner does: a sweep's finished cases go into the cancelled job in the same write, its
  running case stops within about one simulated period; answer request ``n``); ``c <job id>`` (that
  job was cancelled in the store without the runner, which did not answer in time: stop it now).
  End of file: stop (the API process is shutting down, or has died: the runner then stops too,
  releasing its leases). No message is dropped while the runner lives: one the pipe cannot take
  at once (64 kB unread) waits in the API process for a sender thread.
- runner -> API (its stdout, one JSON line each): ``{"ready": true, "server": id}`` once it has
  started, then ``{"workers": n, "dask": status}`` whenever that changes (read every second), which
  ``GET /healthz`` answers from, and ``{"reply": n, "ok": bool}`` to a cancellation.

The store stays the truth. The runner is one server on the store like any other (:mod:`.runner`),
holding its jobs by leases, so several API processes, each with its runner, may share one store,
and a job submitted through one of them is run by its runner. If the runner process dies, the API
process starts a new one (after 1 s, then 2, 4 ... up to 30 s while it keeps failing), which takes
over the jobs of the dead one at once (same host, its pid gone): those running are run again, as
after any server's death, and so are those submitted meanwhile (created claimed by the dead runner;
one more attempt counted). Its output (logs) goes to the API process's standard error.

Run as ``python -m flexswim.service.runner_process`` with the settings as JSON in the environment
variable ``FLEXSWIM_RUNNER_SETTINGS`` (what :class:`RunnerProcess` does); the runner process itself
is :mod:`.runner_child`.
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import select
import subprocess
import sys
import threading
from collections import deque
from collections.abc import Iterable, Sequence
from typing import IO, Any, cast

from .rows import JobRow
from .runner_child import SETTINGS_ENV
from .settings import Settings
from .store import JobStore

log = logging.getLogger("flexswim.service")

READY_TIMEOUT = 300.0  # the longest the API process waits for a runner to start [s]
STOP_TIMEOUT = 60.0  # the longest a stop waits for the runner to release its leases [s]
RESTART_DELAYS = (1.0, 2.0, 4.0, 8.0, 16.0, 30.0)  # before restarting a runner that died [s]
CANCEL_TIMEOUT = 10.0  # the longest a cancellation waits for the runner's answer [s]


class RunnerProcess:
    """The API process's side: starts the runner process, tells it of new and cancelled jobs, keeps
    its last reported Dask state, and starts it again if it dies. It stands in for
    :class:`.runner.Runner` in the routes and the intake (submit_many, cancel, workers,
    dask_status), its store being the API process's."""

    def __init__(self, store: JobStore, settings: Settings):
        self.store, self.settings = store, settings
        self.server_id: str | None = None  # the runner's, once it has said it is ready
        self._proc: subprocess.Popen[bytes] | None = None
        self._state: dict[str, Any] = {"workers": 0, "dask": "starting"}  # as the runner reports it
        self._closing = threading.Event()
        self._supervisor: threading.Thread | None = None
        # Messages the pipe could not take at once, in order, for the sender thread.
        self._write_lock = threading.Lock()
        self._backlog: deque[bytes] = deque()
        self._send_wake = threading.Event()
        # Cancellations waiting for the runner's answer: request number -> (answered, [ok]).
        self._requests = itertools.count()
        self._replies: dict[int, tuple[threading.Event, list[bool]]] = {}

    # -- life cycle --------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the runner process and wait until it is ready (its Dask cluster started, the
        unfinished jobs taken over); RuntimeError if it exits before. Blocking: call it off the event
        loop. From then on a thread watches it, and starts it again if it dies."""
        out = self._spawn()
        self._supervisor = threading.Thread(
            target=self._supervise, args=(out,), name="flexswim-runner-process", daemon=True
        )
        self._supervisor.start()
        threading.Thread(target=self._send_backlog, name="flexswim-runner-sender", daemon=True).start()

    def _spawn(self) -> IO[bytes]:
        """A new runner process, ready: its stdout (the state lines) to read from."""
        # The runner listens on nothing and authenticates nobody: it gets no API keys.
        given = self.settings.model_dump(mode="json", exclude={"api_keys"}) | {"host": "127.0.0.1"}
        env = dict(os.environ, **{SETTINGS_ENV: json.dumps(given)})
        proc = subprocess.Popen(
            [sys.executable, "-m", "flexswim.service.runner_process"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
        )
        stdin, stdout = _stdin(proc), cast(IO[bytes], proc.stdout)  # pipes: made by Popen above
        os.set_blocking(stdin.fileno(), False)  # a notification never blocks a request
        ready = _read_message(stdout, READY_TIMEOUT)
        if not ready or not ready.get("ready"):
            proc.kill()
            proc.wait()
            raise RuntimeError(
                f"the job runner process exited (status {proc.returncode}) before it was ready; "
                "its log is above"
            )
        # Jobs submitted from here on are created claimed by this runner (as a server runs what is
        # submitted to it: no other server takes them meanwhile, and claiming costs no second write).
        # Messages go to it first: a job created claimed by it is then always told to it, and one
        # created claimed by its dead predecessor meanwhile is taken over from the store.
        self.server_id, self._proc = ready["server"], proc
        self.store.lease_new_jobs(ready["server"], self.settings.lease)
        self._state = {"workers": 0, "dask": "running"}
        log.info("job runner process %d started (server %s)", proc.pid, self.server_id)
        return stdout

    def _supervise(self, out: Iterable[bytes]) -> None:
        """Keep the last state the runner reports; when it dies (its stdout ends), start a new one."""
        failures = 0
        while True:
            for line in out:
                try:
                    message = json.loads(line)
                except ValueError:
                    log.warning("job runner process: unreadable line %r", line[:200])
                    continue
                if "reply" in message:
                    waiting = self._replies.get(message["reply"])
                    if waiting is not None:
                        waiting[1].append(bool(message["ok"]))
                        waiting[0].set()
                else:
                    self._state = message
            proc = self._proc
            code = proc.wait() if proc is not None else None
            if self._closing.is_set():
                return
            self._state = {"workers": 0, "dask": "runner restarting"}
            self._proc = None  # told nothing until its successor is ready
            delay = RESTART_DELAYS[min(failures, len(RESTART_DELAYS) - 1)]
            log.error("the job runner process exited (status %s); starting a new one in %g s", code, delay)
            if self._closing.wait(delay):
                return
            try:
                out = self._spawn()
                failures = 0
                if self._closing.is_set() and self._proc is not None:  # stopped while it started
                    _stdin(self._proc).close()  # it stops too
            except Exception as exc:  # noqa: BLE001 - tried again later; the jobs wait in the store
                failures += 1
                log.error("could not start a job runner process (%s)", exc)
                out = iter(())

    def stop(self) -> None:
        """Tell the runner to stop (end of its stdin) and wait until it has released its leases (at
        most STOP_TIMEOUT s, then it is killed: its jobs are then taken over when their leases expire,
        or at once by a server on this host)."""
        self._closing.set()
        self._send_wake.set()
        proc = self._proc
        if proc is None:
            return
        try:
            _stdin(proc).close()
        except OSError:
            pass
        try:
            proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            log.error("the job runner process did not stop within %g s: killed", STOP_TIMEOUT)
            proc.kill()
            proc.wait()
        if self._supervisor is not None:
            self._supervisor.join(timeout=5)

    # -- what the routes ask -----------------------------------------------------------------------
    def _tell(self, line: bytes) -> None:
        """Send messages (lines, PIPE_BUF bytes at most: written whole or not at all) to the runner, without
        waiting: if the pipe is full it waits, in order, for the sender thread. Nothing is sent to a
        runner that has died: its jobs are in the store, and its successor takes them over."""
        proc = self._proc
        if proc is None:
            return
        with self._write_lock:
            if not self._backlog:
                try:
                    os.write(_stdin(proc).fileno(), line)
                    return
                except BlockingIOError:
                    pass
                except (OSError, ValueError):  # the runner has died (or is being stopped)
                    return
            self._backlog.append(line)
        self._send_wake.set()

    def _send_backlog(self) -> None:
        """(sender thread) Write the messages that waited, in order, as the runner reads them."""
        while not self._closing.is_set():
            self._send_wake.wait()
            self._send_wake.clear()
            while self._backlog and not self._closing.is_set():
                proc = self._proc
                if proc is None:  # the runner died: its successor takes over its jobs from the store
                    with self._write_lock:
                        self._backlog.clear()
                    break
                try:
                    stdin = _stdin(proc)
                    select.select([], [stdin], [], 1.0)
                    with self._write_lock:
                        os.write(stdin.fileno(), self._backlog[0])
                        self._backlog.popleft()
                except BlockingIOError:
                    continue
                except (OSError, ValueError):  # the runner has died: its successor takes the jobs
                    with self._write_lock:
                        self._backlog.clear()

    def submit_many(self, jobs: Sequence[JobRow]) -> None:
        """Jobs were created, claimed by the runner: it runs them. Told in as few writes as the pipe
        takes whole (its atomic size)."""
        lines = [f"r {job['id']}\n".encode() for job in jobs]
        per_write = max(1, select.PIPE_BUF // max(len(line) for line in lines)) if lines else 1
        for start in range(0, len(lines), per_write):
            self._tell(b"".join(lines[start : start + per_write]))

    def cancel(self, job_id: str) -> bool:
        """queued/running -> cancelled (False if it had finished), by the runner, which stops its
        tasks and writes a sweep's finished cases into the cancelled job at once. If the runner does
        not answer within CANCEL_TIMEOUT s (or is being restarted), the job is cancelled in the store
        here and the runner told to stop it (its finished cases are then added a moment later)."""
        if self._proc is not None:
            n = next(self._requests)
            answered, ok = self._replies[n] = (threading.Event(), [])
            try:
                self._tell(f"x {n} {job_id}\n".encode())
                if answered.wait(CANCEL_TIMEOUT):
                    return ok[0]
            finally:
                self._replies.pop(n, None)
            log.warning("job %s: the runner did not answer its cancellation; cancelled here", job_id)
        if not self.store.finish(job_id, "cancelled", error="cancelled by request"):
            return False
        self._tell(f"c {job_id}\n".encode())
        return True

    def workers(self) -> int:
        """Dask workers the scheduler knew of at the runner's last report (0 while it is away)."""
        return int(self._state.get("workers", 0))

    def dask_status(self) -> str:
        """The runner's Dask client: 'running' when connected, 'runner restarting' while the runner
        process is being started again."""
        return str(self._state.get("dask", "none"))


def _stdin(proc: subprocess.Popen[bytes]) -> IO[bytes]:
    """The runner's stdin: a pipe (Popen made it), or OSError, as for a runner that has died."""
    if proc.stdin is None:
        raise OSError("the runner process has no stdin pipe")
    return proc.stdin


def _read_message(stream: IO[bytes], timeout: float) -> dict[str, Any] | None:
    """The first JSON line of ``stream`` within ``timeout`` s; None if it ends first."""
    box: list[bytes] = []

    def read() -> None:
        box.append(stream.readline())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout)
    if not box or not box[0]:
        return None
    try:
        return json.loads(box[0])
    except ValueError:
        return None


if __name__ == "__main__":  # the runner process: python -m flexswim.service.runner_process
    from .runner_child import main

    sys.exit(main())
