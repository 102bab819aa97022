"""The one exception type that means "the user's input is wrong".

The CLI turns it into a one-line message and exit code 2; anything else is a bug and keeps
its traceback.
"""


class InputError(ValueError):
    """Bad user input: a malformed file, an impossible request, an unknown name."""
