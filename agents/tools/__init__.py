"""Digital tools of LabSkill's second level: the dose calculator, trial records and notes."""
