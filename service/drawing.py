"""A sweep's figures as PNG bytes, drawn by flexswim.fmu.studies.figures into a folder of their own
(the figures the CLI's sweeps write), for the store's figure table."""

from __future__ import annotations

import tempfile
from typing import Any


def sweep_figure_bytes(cases: list[dict[str, Any]], fit: dict[str, Any]) -> dict[str, bytes]:
    """The sweep figures of flexswim.fmu.studies.figures as {name: PNG bytes}."""
    from flexswim.fmu.studies.figures import sweep_figures

    with tempfile.TemporaryDirectory(prefix="flexswim-figures-") as tmp:
        return {p.stem: p.read_bytes() for p in sweep_figures(cases, fit, tmp)}
