"""Processes on loopback for the tests, the benchmarks and trying things on one machine: `flexswim serve`
as a child process (:func:`start_service`, :func:`wait_healthy`), and a Dask cluster of separate
processes, one `dask scheduler` and any number of `dask worker` processes (one thread each), started
and stopped at will (:class:`ProcessCluster`; with ``scheduler_file=PATH`` they meet through a scheduler
file, as on an HPC cluster), e.g. to try `flexswim serve --scheduler`:

    with ProcessCluster(workers=2) as cluster:
        ...  # flexswim serve --scheduler cluster.address
        cluster.add_worker()
        cluster.kill_scheduler(); cluster.start_scheduler()  # same address
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_service(
    db: str | Path,
    port: int,
    env: dict | None = None,
    log: str | Path | None = None,
    workers: int | None = None,
    cwd: str | Path | None = None,
) -> subprocess.Popen:
    """`flexswim serve` on 127.0.0.1:port with the store ``db``, as a child process.

    Its settings are the defaults plus ``env`` (FLEXSWIM_* variables of this environment are dropped);
    its output goes to the file ``log`` (default: beside the store), never to a pipe, which nobody
    reads and which blocks the server once 64 kB of access log fill it. ``proc.log_path`` names it.
    """
    cmd = [sys.executable, "-m", "flexswim.clients.cli", "serve", "--port", str(port), "--db", str(db)]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    clean = {k: v for k, v in os.environ.items() if not k.startswith("FLEXSWIM_")}
    log_path = str(log or f"{db}.log")
    out = open(log_path, "ab")  # noqa: SIM115 - the child process owns it from here
    try:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=clean | (env or {}), cwd=cwd)
    finally:
        out.close()
    proc.log_path = log_path
    return proc


def runner_processes(api_pid: int) -> list:
    """The job runner processes (psutil) of the `flexswim serve` process ``api_pid``: one by
    default, none with the runner inline."""
    import psutil

    return [c for c in psutil.Process(api_pid).children() if "flexswim.service.runner_process" in c.cmdline()]


def service_log(proc: subprocess.Popen) -> str:
    """What a service started by :func:`start_service` has written so far."""
    try:
        with open(proc.log_path, encoding="utf-8", errors="replace") as f:
            return f.read()
    except OSError:
        return ""


def wait_healthy(base_url: str, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    """Wait until GET /healthz answers 200; RuntimeError (with the log's tail) if the server exits,
    TimeoutError after ``timeout`` s."""
    import httpx

    t0 = time.monotonic()
    with httpx.Client(base_url=base_url, timeout=5) as http:
        while time.monotonic() - t0 < timeout:
            if proc.poll() is not None:
                raise RuntimeError(f"server exited: {service_log(proc)[-2000:]}")
            try:
                if http.get("/healthz").status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
    raise TimeoutError(f"no /healthz 200 from {base_url} within {timeout} s")


def _dask() -> str:
    exe = Path(sys.executable).with_name("dask")
    if not exe.exists():
        raise FileNotFoundError(f"the dask command line is not installed beside {sys.executable}")
    return str(exe)


class ProcessCluster:
    """Scheduler and workers as child processes; the scheduler keeps its port across restarts."""

    def __init__(
        self,
        workers: int = 1,
        port: int | None = None,
        log_dir: str | Path | None = None,
        scheduler_file: str | Path | None = None,
        niceness: int = 0,
    ):
        """``scheduler_file``: the scheduler writes its address there (``dask scheduler
        --scheduler-file``) and the workers find it there (``dask worker --scheduler-file``), as on
        an HPC cluster; None: the workers are given the address. ``niceness``: the workers run at
        it (``nice -n``), as the embedded cluster's do, so that a service on the same cores keeps
        its priority."""
        self.port = port or free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.log_dir = Path(log_dir) if log_dir else None
        self.scheduler_file = Path(scheduler_file) if scheduler_file else None
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self._initial = workers
        self.niceness = niceness

    def _spawn(self, args: list[str], name: str, niceness: int = 0) -> subprocess.Popen:
        out = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_dir / f"{name}.log", "ab")  # noqa: SIM115 - the child owns it
        try:
            nice = ["nice", "-n", str(niceness)] if niceness else []  # nice execs dask: the same pid
            return subprocess.Popen(
                [*nice, _dask(), *args], stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ)
            )
        finally:
            if out is not subprocess.DEVNULL:
                out.close()

    # -- scheduler ---------------------------------------------------------------------------------
    def start_scheduler(self, timeout: float = 30.0) -> None:
        args = ["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"]
        if self.scheduler_file is not None:
            self.scheduler_file.unlink(missing_ok=True)  # a stale file would name a dead scheduler
            args += ["--scheduler-file", str(self.scheduler_file)]
        self.scheduler = self._spawn(args, "scheduler")
        t = time.monotonic()
        while time.monotonic() - t < timeout:
            if self.scheduler.poll() is not None:
                raise RuntimeError("the dask scheduler exited at start-up")
            with socket.socket() as s:
                listening = s.connect_ex(("127.0.0.1", self.port)) == 0
            if listening and (self.scheduler_file is None or self.scheduler_file.is_file()):
                return
            time.sleep(0.1)
        raise TimeoutError(f"no scheduler listening on {self.address} (scheduler file {self.scheduler_file})")

    def kill_scheduler(self) -> None:
        """SIGKILL the scheduler (its workers are left to notice)."""
        if self.scheduler is not None:
            self.scheduler.kill()
            self.scheduler.wait()
            self.scheduler = None

    # -- workers -----------------------------------------------------------------------------------
    def add_worker(self) -> subprocess.Popen:
        where = (
            [self.address] if self.scheduler_file is None else ["--scheduler-file", str(self.scheduler_file)]
        )
        args = ["worker", *where, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"]
        w = self._spawn(args, f"worker-{len(self.workers)}", self.niceness)
        self.workers.append(w)
        return w

    def kill_workers(self) -> None:
        for w in self.workers:
            _kill_tree(w)
        self.workers = []

    def wait_for_workers(self, n: int, timeout: float = 60.0) -> None:
        from distributed import Client

        with Client(self.address, timeout="30s") as c:
            c.wait_for_workers(n, timeout=timeout)

    # -- all ---------------------------------------------------------------------------------------
    def __enter__(self) -> ProcessCluster:
        self.start_scheduler()
        for _ in range(self._initial):
            self.add_worker()
        if self._initial:
            self.wait_for_workers(self._initial)
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for w in self.workers:
            w.send_signal(signal.SIGINT)
        for w in self.workers:
            try:
                w.wait(timeout=10)
            except subprocess.TimeoutExpired:
                _kill_tree(w)
        self.workers = []
        if self.scheduler is not None:
            self.scheduler.send_signal(signal.SIGINT)
            try:
                self.scheduler.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill_scheduler()
            self.scheduler = None


def _kill_tree(proc: subprocess.Popen) -> None:
    """SIGKILL a `dask worker` and the worker process its nanny started."""
    try:
        import psutil

        children = psutil.Process(proc.pid).children(recursive=True)
    except Exception:  # noqa: BLE001 - already gone
        children = []
    proc.kill()
    for c in children:
        try:
            c.kill()
        except Exception:  # noqa: BLE001 - already gone
            pass
    proc.wait()
