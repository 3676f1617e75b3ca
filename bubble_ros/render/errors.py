"""The one exception type of the render and viz subsystems."""


class RenderError(ValueError):
    """Raised for input the renderer or the Rerun logger cannot draw (bad shapes, NaNs, bad options)."""
