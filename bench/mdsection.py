"""Replace one section of a Markdown report in place (the benchmark scripts that own one section)."""

from __future__ import annotations

import argparse
import platform
import subprocess
from collections.abc import Callable
from pathlib import Path


def replace_section(path: Path, heading: str, lines: list[str]) -> None:
    """Put ``lines`` (starting with ``heading``) where ``heading``'s section is, or at the end."""
    text = path.read_text() if path.exists() else ""
    head, sep, rest = text.partition(heading)
    tail = ""
    if sep:
        nxt = min((i for i in (rest.find("\n## "), rest.find("\n### ")) if i >= 0), default=-1)
        tail = rest[nxt + 1 :] if nxt >= 0 else ""
    path.write_text(head.rstrip("\n") + "\n\n" + "\n".join(lines) + ("\n" + tail if tail else ""))


def sections(text: str) -> dict[str, str]:
    """The level-2 sections of a Markdown text, {heading line: section text}, in order."""
    out: dict[str, str] = {}
    parts = ("\n" + text).split("\n## ")
    for part in parts[1:]:
        heading = "## " + part.split("\n", 1)[0]
        out[heading] = ("## " + part).rstrip("\n")
    return out


def foreign_sections(path: Path, own: list[str]) -> list[str]:
    """The sections of the report at ``path`` whose headings are not in ``own`` (the lines a script
    writes), to be kept when that script rewrites the report: other scripts own them."""
    if not path.exists():
        return []
    mine = {line for line in own if line.startswith("## ")}
    return [body for heading, body in sections(path.read_text()).items() if heading not in mine]


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else what the platform module says, for a section's
    provenance line."""
    try:
        return next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def git_commit() -> str:
    """The short hash of the checkout's HEAD ("" outside a git checkout), for a provenance line."""
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip()


def section_main(doc: str, heading: str, make: Callable[[], list[str]]) -> int:
    """Command line of a one-section benchmark: print the section, or --update FILE in place."""
    p = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    p.add_argument("--update", type=Path, help="replace the section in this Markdown file (else print it)")
    a = p.parse_args()
    lines = make()
    if a.update:
        replace_section(a.update, heading, lines)
        print(f"updated {a.update}")
    print("\n".join(lines))
    return 0
