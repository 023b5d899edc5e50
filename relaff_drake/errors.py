"""The one exception type the CLI turns into a message and exit status 2 (never a traceback)."""


class UserError(Exception):
    """Bad input from a user: a file, a scene, a program, an action, a goal. The message says what."""
