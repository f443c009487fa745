"""The ALFWorld text world (alfworld 0.4.2 / textworld), seen as a player sees it.

Imports nothing else of ours; the agent reaches it only through its own text-world protocol
(``agents.household.protocol.TextWorld``), which `AlfworldWorld` satisfies structurally.
"""

from sim.alfworld.data import AlfworldDataError, data_root, ensure_data, game_files
from sim.alfworld.env import AlfworldCatalogue, AlfworldWorld, TextStep, game_id, open_world

__all__ = ["AlfworldWorld", "AlfworldCatalogue", "TextStep", "open_world", "game_id", "AlfworldDataError",
           "data_root", "ensure_data", "game_files"]
