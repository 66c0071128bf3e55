"""Ctrl-C during `flexswim simulate`: a request to stop, honoured between solver steps.

Python turns SIGINT into a KeyboardInterrupt raised wherever the interpreter happens to be; inside the
numba kernels' calls (their cached code is unpickled on first use) that became a SystemError traceback
and lost the run. While :func:`stop_requests` is active, the first Ctrl-C only sets a flag: the run
asks for it before every step (flexswim.fmu.model.steady.run's ``stop``), ends there with the
periods completed so far, and the command writes its outputs (the result, --json, --timeseries,
--plot) and exits 130. A second Ctrl-C quits at once (exit 130, nothing more written).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it


@contextlib.contextmanager
def stop_requests() -> Iterator[threading.Event]:
    """An Event set by the first SIGINT while the block runs (the previous handler is restored after)."""
    requested = threading.Event()

    def on_sigint(signum: int, frame: object) -> None:
        if requested.is_set():
            sys.stderr.write("\nflexswim: interrupted again: quitting now\n")
            sys.stderr.flush()
            os._exit(EXIT_INTERRUPTED)
        requested.set()
        sys.stderr.write("\nflexswim: interrupted: stopping after this step (Ctrl-C again quits at once)\n")
        sys.stderr.flush()

    if threading.current_thread() is not threading.main_thread():  # signals reach the main thread only
        yield requested
        return
    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield requested
    finally:
        signal.signal(signal.SIGINT, previous)
