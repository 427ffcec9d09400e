"""saps: design and assessment of semi-active primary suspensions (SAPS)
for high-speed railway vehicles, on top of the Exudyn multibody library.

Only :mod:`saps.detailed` imports exudyn; everything else is numpy/scipy.
"""

__version__ = "0.1.0"
