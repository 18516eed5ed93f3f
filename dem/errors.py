"""The exception types of ``dem``."""


class DEMError(Exception):
    """Bad DEM input (names the argument, the value and what is allowed) or a refused step."""


class DEMDiverged(DEMError):
    """A particle's position, velocity or spin became NaN or infinite (names the particle's
    id, the quantity and the time)."""


def require(ok: bool, name: str, value, allowed: str) -> None:
    if not ok:
        raise DEMError(f"{name} = {value!r}: {allowed}")
