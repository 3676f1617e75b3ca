"""The one exception type of bag reading and writing."""


class BagError(RuntimeError):
    """A bag that cannot be opened, written or trusted (not MCAP, corrupted, unknown type, bad call)."""
