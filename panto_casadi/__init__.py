"""panto_casadi: articulated pantograph model (PAM) and its two-mass reference model (PRM).

Submodules are imported on demand (``python -m panto_casadi.<command>`` runs them as scripts),
so this package deliberately imports none of them here.
"""

__version__ = "0.1.0"

#: Standard gravity used throughout [m/s^2].
G = 9.81
