"""uavplan.voyage — vessels over time: AIS files (:mod:`.ais`) and tracks sampled at the slot times (:mod:`.tracks`).

Layer: just above the foundation (errors, units, frames); the scenario (:mod:`uavplan.model`)
reads its AIS files through it at load.  Imports nothing above it.
"""
