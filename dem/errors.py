"""The one exception type of ``dem``."""


class DEMError(Exception):
    """Bad DEM input (names the argument, the value and what is allowed) or a refused step."""


def require(ok: bool, name: str, value, allowed: str) -> None:
    if not ok:
        raise DEMError(f"{name} = {value!r}: {allowed}")
