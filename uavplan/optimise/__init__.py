"""uavplan.optimise."""
