"""The FMU binary's exit-time defect under valgrind: pythonfmu's binary alone against it behind the
status front (fmu/fmi/status_shim.c). Deterministic, where the abort it causes is not.

pythonfmu 0.7's binary destroys its interpreter-state shared_ptr in a static destructor at exit,
then resets it again in its library destructor (finalizePythonInterpreter), reading and releasing
a freed control block (upstream issue 229). Whether glibc then aborts depends on what the freed
memory holds; valgrind reports the read every time. A trivial pythonfmu slave (no numba: valgrind
stays under a few minutes) is built twice, plain and with the front, and run by an fmpy host that
exits normally; the verdict counts valgrind's reports inside finalizePythonInterpreter.

    python bench/fmu_exit_valgrind.py        (needs valgrind; about 4 minutes on 2 cores)
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SLAVE = textwrap.dedent(
    """
    from pythonfmu import Fmi2Causality, Fmi2Slave, Real


    class Trivial(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.x = 0.0
            self.register_variable(Real("x", causality=Fmi2Causality.output))

        def do_step(self, current_time, step_size):
            self.x += step_size
            return True
    """
)
HOST = textwrap.dedent(
    """
    import sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier="Trivial",
                    instanceName="s")
    fmu.instantiate(); fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode(); fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.1); fmu.terminate(); fmu.freeInstance()
    """
)


def build(tmp: Path) -> dict[str, Path]:
    from flexswim.fmu.fmi import build as fmu_build
    from pythonfmu import FmuBuilder

    (tmp / "trivial_slave.py").write_text(SLAVE)
    plain = Path(FmuBuilder.build_FMU(tmp / "trivial_slave.py", dest=tmp / "Plain.fmu"))
    front = tmp / "Front.fmu"
    shutil.copy(plain, front)
    fmu_build._front_with_status_shim(front, tmp, model_name="Trivial")
    return {"pythonfmu's binary alone": plain, "behind the status front": front}


def valgrind(fmu: Path, host: Path) -> tuple[int, int]:
    """(host exit status, valgrind reports inside finalizePythonInterpreter)."""
    done = subprocess.run(
        ["valgrind", "--num-callers=8", sys.executable, str(host), str(fmu)],
        capture_output=True,
        text=True,
        env={"PYTHONMALLOC": "malloc", "PATH": "/usr/bin:/bin"},
        timeout=1200,
    )
    reports = done.stderr.split("Invalid")[1:]  # one valgrind report per "Invalid read/write"
    where = [r.split("Block was alloc'd")[0] for r in reports]  # the stack of the access, and the free
    hits = sum("finalizePythonInterpreter" in w and "free'd" in w for w in where)
    return done.returncode, hits


def main() -> int:
    if shutil.which("valgrind") is None:
        print("valgrind is not installed", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="flexswim-exit-") as tmp:
        fmus = build(Path(tmp))
        host = Path(tmp) / "host.py"
        host.write_text(HOST)
        with ThreadPoolExecutor(len(fmus)) as pool:
            results = dict(zip(fmus, pool.map(lambda p: valgrind(p, host), fmus.values()), strict=True))
    for label, (rc, hits) in results.items():
        print(f"{label}: host exit status {rc}, reads of freed memory in finalizePythonInterpreter: {hits}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
