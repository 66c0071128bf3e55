"""How the numba kernels are compiled: the same bits in every process, fast loops, cached code.

Reproducible numbers. The same inputs give the same bits in every process on one machine (the CLI,
an embedded or external Dask worker, the service, an FMU host), whatever the memory layout:

- Every kernel is compiled with the value-preserving fast-math flags only (STRICT_FLAGS: no NaN or
  inf checks, signed zeros ignored, multiply-adds fused), never with reassociation. Reassociation
  lets LLVM vectorise a floating-point sum, and the order of that sum then depends on which version
  of a loop runs: the vectoriser guards a loop that stores into one array while reading another
  with run-time checks on their addresses (overlap, distance) and falls back to the scalar loop
  when they fail. Measured (stop 21): the panel system's Kelvin sum, which stores the body
  circulations while summing them, gave a shed vortex differing in its last bit between two
  processes whose heaps differed, identical inputs otherwise, and sweeps on external Dask workers
  differed from the embedded cluster by ~1e-15 (5 tests failed on an AMD EPYC, AVX-512, machine).
- Without reassociation each vector lane does the scalar loop's operations in the scalar loop's
  order, so both versions give the same bits. The Biot-Savart sums, the hot loops, keep their speed
  by being written with the targets innermost (:func:`.vortex.add_induced_velocity`): each target's
  sum runs over the sources in index order, and the loop over targets vectorises without
  reordering anything.

Across machines (AVX2 against AVX-512, AMD against Intel) the bits may still differ (glibc's libm,
numpy and OpenBLAS dispatch on the CPU); docs/MODEL.md states the measured spread.
FLEXSWIM_FASTMATH=0 in the environment compiles every kernel with no fast-math flag at all (and
without the on-disk cache, so no other build is reused), the reference for estimating that spread.
error_model="numpy" drops Python's division checks; cache=True keeps the compiled code across
processes; nogil lets a kernel run beside other threads.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numba import njit

INV_2PI = 1.0 / (2.0 * np.pi)
FASTMATH = os.environ.get("FLEXSWIM_FASTMATH", "1") != "0"
# LLVM fast-math flags that change no result between a loop's vector and scalar versions: assume no
# NaN or inf operands, ignore the sign of zero, fuse a multiply and an add (the same fusion in both).
STRICT_FLAGS = frozenset({"nnan", "ninf", "nsz", "contract"})
_FLAGS: set[str] | bool = set(STRICT_FLAGS) if FASTMATH else False

F = TypeVar("F", bound=Callable)


def kernel(function: F) -> F:
    """Compile ``function`` as one of the model's numba kernels (the options of the module docstring)."""
    # A numba Dispatcher is called as the function it compiles: typed as that function.
    compiled = njit(cache=FASTMATH, fastmath=_FLAGS, error_model="numpy", nogil=True)(function)
    return compiled  # type: ignore[return-value]
