"""``python -m looming``: the command line."""

from .cli import entry

entry()
