"""The model core: schema, gaits, the panel solver (kernels, wake, panels), the step-by-step simulation,
the steady-state runner and exact theory.

Everything in this package imports its siblings relatively and nothing outside it, so a built FMU can
carry this folder alone and load it under a private name.
"""

__version__ = "0.3.2"
