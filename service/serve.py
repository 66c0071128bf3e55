"""What ``flexswim serve`` does before it serves, and then serving: its settings checked, its scheduler
file found, its port bound and listening, its job store opened, each refusal one line
(:class:`ServeError`, naming the option of ``flexswim serve``, which the settings' names match); then
the app served on that socket by uvicorn.

The port comes first: a busy one is a one-line error before the store is opened, Dask started or any
job taken over (the app's lifespan, which starts the runner, runs only once uvicorn has the socket).
"""

from __future__ import annotations

import errno
import socket
import sqlite3
import sys
from collections.abc import Mapping
from typing import Any

import uvicorn
from pydantic import ValidationError

from .app import create_app
from .settings import Settings
from .store import JobStore


class ServeError(Exception):
    """Why the service cannot start, in one line."""


def settings_from(given: Mapping[str, Any]) -> Settings:
    """The settings of the environment (FLEXSWIM_*) with the values ``given`` (a None is not given);
    ServeError with each problem's message if they are not valid settings."""
    try:
        return Settings(**{k: v for k, v in given.items() if v is not None})
    except ValidationError as exc:
        raise ServeError("; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())) from exc


def listen(host: str, port: int) -> socket.socket:
    """A TCP socket listening on host:port (SO_REUSEADDR, as uvicorn's own); connections wait in its
    backlog until uvicorn serves it. A port in use, or an address that cannot be bound, is a
    ServeError of one line."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise ServeError(f"--host {host}: cannot resolve it ({exc.strerror})") from exc
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        # Listen now: two sockets with SO_REUSEADDR may both bind a port that nobody listens on.
        sock.listen(2048)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise ServeError(
                f"{host}:{port} is already in use (another flexswim serve?): choose another --port "
                "or stop the process that holds it"
            ) from exc
        raise ServeError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from exc
    return sock


def prepare(settings: Settings) -> socket.socket:
    """Everything the service needs that can be checked before it starts: the scheduler file exists,
    the port is bound and listening (:func:`listen`), the job store opens. Returns the listening
    socket for :func:`serve`; ServeError (the socket closed) otherwise."""
    if settings.scheduler_file is not None and not settings.scheduler_file.is_file():
        raise ServeError(
            f"--scheduler-file {settings.scheduler_file}: no such file (start the scheduler first)"
        )
    sock = listen(settings.host, settings.port)
    try:
        try:  # a store that cannot be opened is a one-line error here, not a traceback at start-up
            JobStore(settings.db).close()
        except sqlite3.Error as exc:
            raise ServeError(f"--db {settings.db}: cannot open the job store ({exc})") from exc
    except BaseException:
        sock.close()
        raise
    return sock


def serving_line(sock: socket.socket) -> str:
    """The line `flexswim serve` prints first: the address it serves, as a URL to open."""
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    return (
        f"flexswim: serving on http://{shown}:{port} (the web page; API docs at http://{shown}:{port}/docs)"
    )


def serve(settings: Settings, sock: socket.socket) -> None:
    """Serve the app of ``settings`` on ``sock`` (from :func:`prepare`) until stopped; the socket is
    closed at the end. One API process (no --reload) and its job runner (a child process by default),
    to which the embedded cluster belongs. Other servers may share the store: jobs are leased
    (:mod:`.leases`), each runs once."""
    try:
        print(serving_line(sock), file=sys.stderr, flush=True)
        config = uvicorn.Config(create_app(settings), log_level="info")
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        sock.close()
