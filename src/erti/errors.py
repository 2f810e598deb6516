"""The one error type erti raises for bad input."""


class ErtiError(Exception):
    """A user-facing error: bad input file, malformed config, impossible parameter.

    The message is one line naming the offending file, key or value and the problem.
    The command-line interface prints it as ``erti: error: <message>`` and exits with
    status 2, never a traceback.
    """
