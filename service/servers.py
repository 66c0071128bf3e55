"""The server registry: the service processes on one store (a row of ``servers`` each while it runs),
so that a server can tell which lease holders on its host have died, and a clean shutdown can
release its leases."""

from __future__ import annotations

import os
import socket
import time

from .db import Database, now
from .liveness import alive, process_started
from .rows import ServerRow, server_row


class ServerRegistry(Database):
    """The ``servers`` table (and, at a server's clean shutdown, the leases it held)."""

    def register_server(self, server: str) -> None:
        """Record this process as server ``server`` (its host, pid and the pid's start time, so that a
        server on the same host can tell that it has died: :meth:`dead_servers`)."""
        pid = os.getpid()
        self._update(
            "INSERT OR REPLACE INTO servers (id, host, pid, pid_started, started_at, seen_at) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (server, socket.gethostname(), pid, process_started(pid), now(), time.time()),
        )

    def unregister_server(self, server: str) -> None:
        """A clean shutdown: release the server's leases (its unfinished jobs are claimable at once by
        any server, and rerun) and forget the server."""
        with self._lock, self._db:
            self._db.execute(
                "UPDATE jobs SET lease_owner = '', lease_expires = NULL "
                "WHERE lease_owner = ? AND status IN ('queued', 'running')",
                (server,),
            )
            self._db.execute("DELETE FROM servers WHERE id = ?", (server,))

    def servers(self) -> list[ServerRow]:
        """The servers registered on this store (each with host, pid, pid_started, seen_at)."""
        with self._lock:
            return [server_row(r) for r in self._db.execute("SELECT * FROM servers ORDER BY started_at")]

    def dead_servers(self, forget_after: float = 3600.0) -> list[str]:
        """Ids of registered servers known to be dead: on this host (same hostname) with no process of
        their pid, or with a process of that pid started at another time (the pid was reused). A server
        on another host is never known dead: its jobs wait for their leases to expire. (Containers that
        share a store need distinct hostnames: a server in another PID namespace of the same hostname
        would look dead, and lose its jobs to a takeover.) Rows of servers not seen for
        ``forget_after`` s are deleted (their leases have long expired)."""
        host, dead = socket.gethostname(), []
        for srv in self.servers():
            if (
                srv["host"] == host
                and srv["pid"] != os.getpid()
                and not alive(srv["pid"], srv["pid_started"])
            ):
                dead.append(srv["id"])
        self._update("DELETE FROM servers WHERE seen_at < ?", (time.time() - forget_after,))
        return dead
