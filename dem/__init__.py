"""dem: the numba soft-sphere DEM of vansdem (issue 3; nothing is implemented here yet)."""
