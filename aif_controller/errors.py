"""Errors the command line turns into one clear line and an exit code, never a traceback."""
import difflib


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


def closest(name: str, known) -> str | None:
    """The known name closest to a mistyped one (difflib's ratio at least 0.6), else None: what
    an error's ``did you mean ...?`` names."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return close[0] if close else None
