"""Widgets of the console, one module each; the run and replay screens share them."""
