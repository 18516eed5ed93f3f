class CouplingError(Exception):
    """A coupled run that cannot go on; the message names the scene key or argument, the value
    and what is allowed."""
