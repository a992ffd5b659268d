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


def _run() -> int:
    try:
        from .cli import main  # NumPy and SciPy load here
    except BaseException as exc:  # noqa: BLE001 - only an interrupt is ours to word
        if _interrupted(exc):
            print("error: interrupted", file=sys.stderr)
            return 130
        raise
    return main()


if __name__ == "__main__":
    sys.exit(_run())
