"""The error a user can cause: caught at the edge (CLI, stage) and shown as one line."""


class LvdError(Exception):
    """An error in the user's input or environment, with a message that names the culprit."""
