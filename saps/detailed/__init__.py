"""Detailed (Exudyn) model of the vehicle: flexible car-body and its assembly.

Sub-modules (imported explicitly, none is imported here, so that
``import saps.detailed`` stays cheap and does not pull in exudyn):

- :mod:`saps.detailed.fe`: hexahedral finite elements (hex8 with incompatible
  modes), a rectilinear box mesher and sparse assembly; numpy/scipy only.
- :mod:`saps.detailed.carbody`: the 3D FE model of the car-body, its modes
  (free-free or Craig-Bampton), mode classification, neutral axis, the disk
  cache of modes and the import of a user's own Abaqus FE matrices.
"""
