"""``shoal.scenarios``: the shipped scenarios (``<name>.toml``) as package data.

A data package, no code: the core's scenario reader (``shoal.scenario_io``) and the launcher
both read it, so neither depends on the other for it.  ``examples/`` holds the initial
positions ``shoal plan`` reads in the README's example.
"""
