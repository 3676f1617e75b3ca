"""Errors of the film core."""


class FilmError(Exception):
    """Invalid scene, parameter or film state (the message names the field and the allowed range)."""
