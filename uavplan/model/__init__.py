"""uavplan.model."""
