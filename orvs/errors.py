"""The one exception type the CLI turns into a one-line message."""


class OrvsError(Exception):
    """An error the user can act on: says which file, line, byte or parameter,
    and what was expected. The CLI prints it as one line and exits with 2."""
