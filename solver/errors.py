"""Errors raised for bad user input.

Every check of the user's input (files, curves, webs, designs, command-line
and design-file values, drag targets) raises :class:`InputError` with one
line that names what is wrong (and the vertex or row) and how to fix it. The
command line turns it into exit code 2; the Blender operators into an ERROR
report. Misuse of the Python API by a calling program (an unknown rule or
back-end name, arrays of the wrong shape handed to ``Solver`` or
``Problem``) may raise a plain ``ValueError`` instead; ``InputError`` is a
``ValueError``, so ``except ValueError`` catches both.
"""


class InputError(ValueError):
    """Bad input: a one-line, user-facing message."""
