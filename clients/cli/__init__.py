"""The ``flexswim`` command line. Spec options are generated from the one schema (flexswim.fmu.model.schema).

Exit codes: 0 success, 1 a run that failed or did not converge (or a service that cannot be reached),
2 bad input (one line on stderr). With --json, stdout holds exactly one JSON document; progress and
logs go to stderr.

Modules: :mod:`.parser` (the subcommands and their options), :mod:`.options` (the spec options from
the schema), :mod:`.local` (simulate, sweep, fit, fmu build, serve), :mod:`.remote` (submit, jobs),
:mod:`.outputs` (output files and folders checked before a run), :mod:`.progress` (simulate's
progress estimate).
"""

from __future__ import annotations

import sys

from flexswim.fmu.model.schema import format_validation_error, one_line
from pydantic import ValidationError

from .errors import UsageError
from .options import spec_options
from .parser import build_parser
from .remote import ServiceUnreachable

__all__ = ["build_parser", "main", "spec_options"]


def main(argv: list[str] | None = None) -> int:
    """Run the command in argv (default sys.argv[1:]) and return its exit code (see the module doc)."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UsageError as exc:
        print(f"flexswim: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        print(f"flexswim: invalid spec: {one_line(format_validation_error(exc))}", file=sys.stderr)
        return 2
    except ServiceUnreachable as exc:
        print(f"flexswim: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("flexswim: interrupted", file=sys.stderr)
        return 130
