"""The LabEvolver lab console: CLI, Textual app, wiring of sim + agents + memory + recordings."""

__version__ = "0.1.0"
