"""Bit-identical numbers in every execution context on one machine (fmu/model/jit.py, module
docstring): the same spec gives the same bits whatever the memory layout of the process.

The reference is the same computation in another process (or at another address): exact equality, no
tolerance. Measured before the kernels were compiled without reassociation: a free swimmer's records
differed in their last bits between two processes whose heaps differed (here: after allocating a few
arrays of other sizes first), and so did sweeps on external Dask workers and the embedded cluster.
"""

import subprocess
import sys

import numpy as np
import pytest
from flexswim.fmu.model import vortex

TRACE = """
import hashlib, sys
import numpy as np
junk = [np.empty(int(n)) for n in sys.argv[1:]]  # a different heap layout for every later array
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.simulation import Simulation
spec = Spec.model_validate({"drag": {"cp": 0.01}, "numerics": {"panels": 10, "steps_per_period": 20}})
sim = Simulation(spec, initial_speed=0.8)
for _ in range(120):
    sim.step()
print(hashlib.sha256(b"".join(v.tobytes() for v in sim.records().values())).hexdigest())
"""


def test_a_simulation_gives_the_same_bits_whatever_the_heap_layout():
    digests = {
        subprocess.run(
            [sys.executable, "-c", TRACE, *junk], capture_output=True, text=True, check=True
        ).stdout.strip()
        for junk in ([], ["5", "7", "100000"], ["3", "100", "2000"], ["1", "1", "1", "40000"])
    }
    assert len(digests) == 1, digests


def _at(a: np.ndarray, offset: int) -> np.ndarray:
    """A copy of ``a`` starting ``offset`` doubles into a fresh buffer (another alignment)."""
    buf = np.empty(a.size + 16)
    view = buf[offset : offset + a.size]
    view[:] = a
    return view


@pytest.mark.parametrize("targets,sources", [(10, 37), (40, 900), (300, 300)])
def test_the_biot_savart_sum_does_not_depend_on_alignment(targets, sources):
    rng = np.random.default_rng(7)
    tx, ty = rng.standard_normal((2, targets))
    sx, sy, sg = rng.standard_normal((3, sources))
    out = set()
    for offset in range(8):  # every alignment modulo 64 bytes
        u, v = _at(np.zeros(targets), offset), _at(np.zeros(targets), (offset + 3) % 8)
        vortex.add_induced_velocity(
            _at(tx, offset), _at(ty, (offset + 1) % 8), _at(sx, (offset + 2) % 8), _at(sy, offset),
            _at(sg, (offset + 5) % 8), 1e-4, u, v,
        )  # fmt: skip
        out.add(u.tobytes() + v.tobytes())
    assert len(out) == 1
