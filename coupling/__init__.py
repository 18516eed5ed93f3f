"""coupling: scenes, the run driver and (to come) the CFD-DEM coupling manager."""
