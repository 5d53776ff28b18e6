"""An honest exit for executables whose capability is still an open issue."""

import sys


def exit_not_available(what: str, issue: int) -> None:
    """Say which issue will provide ``what`` and exit with status 2, never pretending."""
    print(f"{what}: not available yet: issue {issue} (see `issues show {issue}`)", file=sys.stderr)
    sys.exit(2)
