"""``python -m solver``: see :mod:`solver.cli`."""
import sys


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was raised while handling, a Ctrl+C: an
    interrupt while NumPy loads can surface as its ImportError."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


#: Set by :func:`_on_sigint`: a Ctrl+C arrived. An interrupt inside a C
#: extension's import of NumPy (SciPy's) is printed by NumPy and replaced by
#: "ImportError: numpy._core.multiarray failed to import", with no link back
#: to the KeyboardInterrupt: only this flag tells that import error from a
#: broken installation.
SIGINT_SEEN = False


def _on_sigint(signum, frame):
    """SIGINT handler: Python's own (raise KeyboardInterrupt), noting it first."""
    global SIGINT_SEEN
    SIGINT_SEEN = True
    raise KeyboardInterrupt


def _run() -> int:
    import signal

    try:
        signal.signal(signal.SIGINT, _on_sigint)
    except ValueError:  # not the main thread (run from a test's thread): Python's own stays
        pass
    # NumPy prints an interrupt inside a C extension's import of it (PyErr_Print,
    # a traceback) before it raises its ImportError: what the import writes
    # to stderr is held back, and dropped when the import was interrupted
    import io

    real, held = sys.stderr, io.StringIO()
    if real is not None:  # None: started with stderr closed (2>&-); print() skips it
        sys.stderr = held
    try:
        try:
            from .cli import main  # NumPy and SciPy load here
        finally:
            sys.stderr = real
    except BaseException as exc:  # noqa: BLE001 - only an interrupt is ours to word
        if _interrupted(exc) or SIGINT_SEEN:
            print("error: interrupted", file=sys.stderr)
            return 130
        _write(real, held.getvalue())
        raise
    if SIGINT_SEEN:  # an interrupt something swallowed during the import
        print("error: interrupted", file=sys.stderr)
        return 130
    _write(real, held.getvalue())  # an import's warnings, if any
    return main()


def _write(stream, text):
    if stream is not None and text:
        stream.write(text)


if __name__ == "__main__":
    sys.exit(_run())
