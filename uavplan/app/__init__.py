"""uavplan.app."""
