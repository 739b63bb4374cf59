"""Errors caused by the user's input (files, parameters, addresses): the CLI
prints them as one line naming what is wrong and exits with status 2."""

__all__ = ["UserError"]


class UserError(Exception):
    """Bad input named in the message; nothing recorded or running was changed."""
