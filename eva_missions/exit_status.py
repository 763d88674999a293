"""Exit status of every ``eva`` command: one definition."""

EXIT_OK = 0  # the mission succeeded (or the command did its job)
EXIT_FAILURE = 1  # the mission failed; its report says why
EXIT_BAD_INPUT = 2  # a bad file, argument or backend: one line on stderr says which
EXIT_INTERRUPTED = 130  # Ctrl-C, SIGTERM or `eva cancel`: the report says CANCELLED
