"""The command palette (ctrl+p): what can be done from the screen you are on."""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterator

from textual.binding import Binding
from textual.command import DiscoveryHit, Hit, Hits, Provider

from agents.safety.approval import MODES
from labconsole.app.example_queries import EXAMPLE_QUERIES
from labconsole.runtime.pacing import SPEEDS, speed_label

Command = tuple[str, str, Callable[[], Any]]


class ConsoleCommands(Provider):
    """Context-aware: the active screen's enabled key actions, approval modes and speeds on the
    run screen, example queries on the memory screen, and the app-wide screens and themes."""

    def _commands(self) -> Iterator[Command]:
        from labconsole.app.screens.memory import MemoryScreen
        from labconsole.app.screens.run import RunScreen

        screen, app = self.screen, self.app
        for b in type(screen).__dict__.get("BINDINGS", []):
            if isinstance(b, Binding) and screen.check_action(b.action, ()):
                yield f"{b.description} ({app.get_key_display(b)})", b.tooltip, partial(screen.run_action, b.action)
        if isinstance(screen, RunScreen):
            for mode in MODES:
                yield f"Approval mode: {mode}", "always: every action; risky: rules decide; never: no one is asked", partial(screen.set_mode, mode)
            for speed in SPEEDS:
                yield f"Speed: {speed_label(speed)}", "lab seconds per wall second for this trial", partial(screen.set_speed, speed)
        if isinstance(screen, MemoryScreen):
            for i, (title, _) in enumerate(EXAMPLE_QUERIES):
                yield f"Query: {title}", "put this example in the editor and run it", partial(screen.load_example, i)
        for b in type(app).__dict__.get("BINDINGS", []):
            if isinstance(b, Binding) and b.id:
                yield f"{b.description} ({app.get_key_display(b)})", b.tooltip, partial(app.run_action, b.action)
        for theme in sorted(app.available_themes):
            yield f"Theme: {theme}", "change the console's colours", partial(setattr, app, "theme", theme)

    async def discover(self) -> Hits:
        for text, help_text, callback in self._commands():
            yield DiscoveryHit(text, callback, help=help_text)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for text, help_text, callback in self._commands():
            score = matcher.match(text)
            if score > 0:
                yield Hit(score, matcher.highlight(text), callback, text=text, help=help_text)


def screenshot_folder() -> tuple[Path, str]:
    """Where the palette's Screenshot saves: ``~/Downloads`` when it exists, else the current
    folder; with a note saying why when it is not Downloads."""
    downloads = Path.home() / "Downloads"
    if downloads.is_dir():
        return downloads, ""
    return Path.cwd(), f" (there is no {downloads} folder)"


def take_screenshot(app: Any, folder: Path | None = None) -> Path | None:
    """Save an SVG of the screen and tell the person where it went, or why it did not."""
    where, note = (folder, "") if folder is not None else screenshot_folder()
    try:
        path = Path(app.save_screenshot(path=str(where)))
    except OSError as exc:
        app.notify(f"could not save the screenshot in {where}: {exc.strerror or exc}", title="Screenshot", severity="error")
        return None
    app.notify(f"saved {path}{note}", title="Screenshot")
    return path
