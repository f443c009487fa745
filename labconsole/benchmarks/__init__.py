"""Benchmarks: each module exposes NAME, HELP, add_arguments(parser) and run(args) -> dict."""
