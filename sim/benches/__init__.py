"""Benches without robot physics that satisfy the agent's ``LabInterface`` as ``sim.Lab`` does.

Like all of ``sim`` they import nothing of the agent's: what they show the camera comes from
sim's own scene (``sim.scene``), so the agent's perception is checked against the simulator's
labware, not against its own catalogue.
"""
