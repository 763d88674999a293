"""Exit status of every ``eva`` command: one definition."""

import gc

EXIT_OK = 0  # the mission succeeded (or the command did its job)
EXIT_FAILURE = 1  # the mission failed; its report says why
EXIT_BAD_INPUT = 2  # a bad file, argument or backend: one line on stderr says which
EXIT_INTERRUPTED = 130  # Ctrl-C, SIGTERM or `eva cancel`: the report says CANCELLED


def leaving_process(code: int) -> int:
    """``code``, for a process that exits now (its entry point, not a caller in a test).

    Everything alive then lives until the end anyway: freezing it spares the
    interpreter's final garbage collections a walk over every object (about 0.06 s of
    each ``eva run``'s exit, and as much again of its simulator's). Nothing is left
    unfinalised that matters: files, sessions and journals are closed before this.
    """
    gc.freeze()
    return code
