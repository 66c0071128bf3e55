"""The FMU binary's exit-time defect under valgrind: pythonfmu's and pythonfmu3's binaries alone
against them behind the status fronts (fmu/fmi/status_shim.c, status_shim3.c). Deterministic,
where the abort it causes is not.

pythonfmu 0.7's binary (and pythonfmu3 0.3's, the same code) destroys its interpreter-state
shared_ptr in a static destructor at exit, then resets it again in its library destructor
(finalizePythonInterpreter), reading and releasing a freed control block (upstream issue 229).
Whether glibc then aborts depends on what the freed memory holds; valgrind reports the read every
time. A trivial slave per FMI version (no numba: valgrind stays under a few minutes) is built
twice, plain and with the front, and run by an fmpy host that exits normally; the verdict counts
valgrind's reports inside finalizePythonInterpreter.

    python bench/fmu_exit_valgrind.py            (needs valgrind; 75 s here on 2 cores)
    python bench/fmu_exit_valgrind.py --fmi 3    (one FMI version: 26 s)

Measured here (valgrind 3.19, pythonfmu 0.7.0, pythonfmu3 0.3.4): pythonfmu's binary alone 1 read
of freed memory, pythonfmu3's alone 2, behind either front 0; every host exited with status 0.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SLAVES = {
    2: textwrap.dedent(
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
    ),
    3: textwrap.dedent(
        """
        from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64

        CONTINUOUS = Fmi3Variability.continuous


        class Trivial(Fmi3Slave):
            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.time, self.x = 0.0, 0.0
                self.register_variable(
                    Float64("time", causality=Fmi3Causality.independent, variability=CONTINUOUS)
                )
                self.register_variable(Float64("x", causality=Fmi3Causality.output, variability=CONTINUOUS))

            def do_step(self, current_time, step_size):
                self.x += step_size
                return True
        """
    ),
}
HOST = textwrap.dedent(
    """
    import sys
    from fmpy import extract, read_model_description
    md = read_model_description(sys.argv[1])
    where = extract(sys.argv[1])
    if md.fmiVersion.startswith("2"):
        from fmpy.fmi2 import FMU2Slave
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier="Trivial", instanceName="s")
        fmu.instantiate(); fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        from fmpy.fmi3 import FMU3Slave
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=where, modelIdentifier="Trivial", instanceName="s")
        fmu.instantiate(); fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.1); fmu.terminate(); fmu.freeInstance()
    """
)
WRAPPERS = {2: "pythonfmu", 3: "pythonfmu3"}


def build(tmp: Path, fmi: int) -> dict[str, Path]:
    """The trivial slave's FMU of FMI version ``fmi``: pythonfmu's binary alone, and behind the front."""
    from flexswim.fmu.fmi import build as fmu_build

    if fmi == 2:
        from pythonfmu import FmuBuilder
    else:
        from pythonfmu3 import FmuBuilder
    folder = tmp / f"fmi{fmi}"
    folder.mkdir()
    (folder / "trivial_slave.py").write_text(SLAVES[fmi])
    dest = folder / "Plain.fmu" if fmi == 2 else folder
    plain = Path(FmuBuilder.build_FMU(folder / "trivial_slave.py", dest=dest))
    front = folder / "Front.fmu"
    shutil.copy(plain, front)
    fmu_build._front_with_status_shim(front, folder, model_name="Trivial", fmi=fmi)
    return {
        f"FMI {fmi}.0, {WRAPPERS[fmi]}'s binary alone": plain,
        f"FMI {fmi}.0, behind the status front": front,
    }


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmi", type=int, choices=[2, 3], action="append", help="FMI version (default both)")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("valgrind is not installed", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="flexswim-exit-") as tmp:
        fmus: dict[str, Path] = {}
        for fmi in args.fmi or [2, 3]:
            fmus.update(build(Path(tmp), fmi))
        host = Path(tmp) / "host.py"
        host.write_text(HOST)
        with ThreadPoolExecutor(2) as pool:  # two at a time: valgrind takes a core each
            results = dict(zip(fmus, pool.map(lambda p: valgrind(p, host), fmus.values()), strict=True))
    for label, (rc, hits) in results.items():
        print(f"{label}: host exit status {rc}, reads of freed memory in finalizePythonInterpreter: {hits}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
