"""shoal.launch: the CLI, scenario loading, process spawning, sweeps and reports."""
