"""Errors raised for bad user input.

Every check in the solver raises :class:`InputError` with one line that names
what is wrong (and the vertex or row) and how to fix it. The command line turns
it into exit code 2; the Blender operators into an ERROR report.
"""


class InputError(ValueError):
    """Bad input: a one-line, user-facing message."""
