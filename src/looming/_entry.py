"""The console script: signals handled first, then the command line loaded, so that Ctrl-C or
SIGTERM at any moment, start-up included, ends with one line and exit code 130 or 143, never
a traceback (:mod:`looming.core.signals`)."""

import sys

from .core import signals


def entry() -> None:
    """``looming ...``: run :func:`looming.cli.main` and exit with its code."""
    signals.install()
    try:
        from .cli import main

        code = main()
    except KeyboardInterrupt:
        signals.ignore()
        sys.stderr.write(signals.word() + "\n")
        code = signals.exit_code()
    if signals.received() is not None:
        signals.ignore()  # a later signal must not turn the exit code into a kill
    sys.exit(code)
