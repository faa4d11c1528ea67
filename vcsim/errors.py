"""The one exception type the command line turns into a one-line message."""


class VcsimError(ValueError):
    """A user-facing error: bad configuration, bad input file, bad request.

    The CLI prints ``vcsim: error: <message>`` and exits with status 2; the library
    raises it wherever input is not physical or not what was asked for.
    """


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type name if it has none)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
