"""The one exception type of the hand-input subsystem."""


class InputError(ValueError):
    """Invalid skeleton data, stabilizer parameter or missing optional SDK (the message says what to fix)."""
