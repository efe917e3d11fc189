"""What a run leaves: the run state fed by every message, the MCAP recorder, ``summary.json``,
the safety / liveness / accounting checks, tables, plots, videos and sweep results."""
