"""pytest set-up. Its folder (tests/) is put on sys.path, so the test tools import as ``support.*``.

Markers (pyproject.toml): ``slow`` (a live server, a Dask cluster, schemathesis, long physics runs),
``faults`` (fault injection: killed processes, full or read-only stores). The fast loop is
``pytest -m "not slow and not faults"``.
"""

import os
import sys

_exit_status: int | None = None


def pytest_sessionfinish(session, exitstatus):
    global _exit_status
    _exit_status = int(exitstatus)


def pytest_unconfigure(config):
    """Known upstream defect: pythonfmu's binary releases its interpreter-state shared_ptr from a
    library destructor after the C++ static destructor has freed it, a write into freed heap memory
    (NTNU-IHB/PythonFMU issue 229), at process exit, where glibc may abort ("corrupted double-linked
    list") after all the work is done. The FMUs' status fronts mend it (status_shim.c, status_shim3.c;
    the host script of test_cosimulation exits normally to show it); an FMU built without a compiler
    (test_fmu) keeps it. The results are final by then: a session that loaded
    FMUs through fmpy ends with os._exit and its own exit status, skipping those destructors.
    README, section FMU, "Known limits", says what a host sees."""
    if _exit_status is not None and any(m.startswith("fmpy.fmi") for m in sys.modules):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status)
