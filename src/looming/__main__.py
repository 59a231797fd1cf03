"""``python -m looming``: the command line."""

from ._entry import entry

entry()
