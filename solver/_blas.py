"""Keep BLAS/LAPACK single-threaded while the solver runs.

Our dense kernels are small (batched 12x12 and 21x21 blocks, a banded
Cholesky of bandwidth ~200): a second BLAS thread gains little on an idle
machine, and on a busy one (Blender's UI, other processes, a 2-core CI box)
OpenBLAS's spinning threads make the same call several times slower
(measured on the 2-core CI machine: the 42x36 banded factorization takes
12 ms with one thread and 18 ms with two when idle; with one other busy
process, 12 ms and 43 ms; earlier, on a loaded machine, two threads took
140-500 ms). ``threadpoolctl`` (bundled with the
extension as a pure-Python wheel) sets the limit for the duration of a
``with blas_threads():`` block only, so other code keeps its settings.
Set ``GRIDSHELL_BLAS_THREADS`` to change the limit (0: leave BLAS alone).
"""
from __future__ import annotations

import contextlib
import os

try:  # optional: without it BLAS keeps its own thread count
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - depends on the environment
    ThreadpoolController = None

_controller = None


def blas_threads():
    """Context manager limiting BLAS to ``GRIDSHELL_BLAS_THREADS`` (default 1) threads."""
    global _controller
    limit = int(os.environ.get("GRIDSHELL_BLAS_THREADS", "1") or 0)
    if ThreadpoolController is None or limit <= 0:
        return contextlib.nullcontext()
    if _controller is None:
        _controller = _new_controller()
    return _controller.limit(limits=limit, user_api="blas")


def _new_controller():
    """A ThreadpoolController, made with Ctrl+C held back: it finds the BLAS
    libraries through a ctypes callback, and a KeyboardInterrupt raised
    inside one is printed as a traceback and swallowed (the command then
    ran on and exited 0). Held, it is passed on right after, to the handler
    that was there. (Masking SIGINT does not do it: another thread, one of
    BLAS's, takes the signal and Python still runs its handler here.)"""
    import signal
    import threading

    prev = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or prev is None:
        return ThreadpoolController()  # not ours to change (a thread; a C handler)
    held = []
    signal.signal(signal.SIGINT, lambda signum, frame: held.append(frame))
    try:
        controller = ThreadpoolController()
    finally:
        signal.signal(signal.SIGINT, prev)
        if held:  # passed on also when the scan failed
            if callable(prev):
                prev(signal.SIGINT, held[0])  # Python's own raises KeyboardInterrupt
            elif prev == signal.SIG_DFL:  # pragma: no cover - no Python handler at all
                os.kill(os.getpid(), signal.SIGINT)
    return controller
