"""Checks that code is vectorized, for tests (a plain module, not a test
file): counted, not timed, so a busy machine cannot fail them (speed figures
belong in bench/)."""
from __future__ import annotations


def python_lines(f) -> int:
    """How many Python lines ``f()`` executes (in every Python frame it
    enters): a vectorized function runs as many for a large input as for a
    small one, which a per-vertex Python loop does not, even one whose body
    is NumPy calls only."""
    import sys

    count = [0]

    def trace(frame, event, arg):
        if event == "line":
            count[0] += 1
        return trace

    old = sys.gettrace()
    sys.settrace(trace)
    try:
        f()
    finally:
        sys.settrace(old)
    return count[0]
