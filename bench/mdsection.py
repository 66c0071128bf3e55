"""Replace one section of a Markdown report in place (the benchmark scripts that own one section)."""

from __future__ import annotations

import argparse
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
