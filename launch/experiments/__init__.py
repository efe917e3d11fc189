"""Many runs: ``shoal sweep`` (grids of sizes, seeds, controllers), scaling a scenario to N
vehicles, in-process fault runs, ``shoal fuzz``."""
