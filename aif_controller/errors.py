"""Errors the command line turns into one clear line and an exit code, never a traceback."""


class UserError(Exception):
    """Bad input: a file, route, parameter or option the user can fix. Exit code 2.

    The message names the file or parameter and says what to do.
    """

    exit_code = 2


class SimulationError(Exception):
    """SUMO (or the model) failed during a run that had started. Exit code 3."""

    exit_code = 3


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is when it arrives, so that it unwinds as on Ctrl-C
    (runs in flight stopped, locks released, scratch removed, aggregates written). Exit code 143
    (128 + SIGTERM)."""

    exit_code = 143
