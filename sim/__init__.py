"""The simulated lab: MuJoCo bench, PHREEQC chemistry, instruments and the hidden lab profile.

Imports nothing else of ours; ``agents`` reaches it only through ``LabInterface``.
"""

from sim.lab import Lab, LabCfg

__all__ = ["Lab", "LabCfg"]
