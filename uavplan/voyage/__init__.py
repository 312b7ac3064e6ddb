"""uavplan.voyage.tracks."""
