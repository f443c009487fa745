"""The agent: Observer, LabSkill, Operator policies, Supervisor, safety gate, Strategist, trial loop.

Never imports ``sim``: the agent sees a lab only through ``agents.lab_interface.LabInterface``.
"""
