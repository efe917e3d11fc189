"""The exit codes of every ``shoal`` command: one meaning per code across all of them.

``shoal run`` (multi-process and ``--inproc``), ``plan``, ``report``, ``view``, ``sweep``,
``fuzz``, ``auth``, and the ``router`` / ``world`` / ``agent`` processes return these and
nothing else (a child killed by a signal shows as a negative code in ``summary.json``
``processes``, which is the supervisor's report, not an exit code of ours).  Plain
constants, no IO; the table is in README.md ("Exit codes") and docs/run.md.
"""

#: done: the command did what it was asked (``shoal run``: formation complete, every
#: process exited 0)
OK = 0
#: a failure: a stage timed out, a required process died or exited non-zero, the outputs
#: (or figures) could not be written, a fuzz check did not hold
FAIL = 1
#: bad input: a bad flag, scenario key, override, fault spec, file or id (argparse's own)
INPUT = 2
#: ``shoal run``: everything ran cleanly but the formation was not
#: complete by ``run.max_sim_s`` (``shoal sweep`` records it as a point's ``not_converged``)
NOT_CONVERGED = 3
#: the bus is unreachable: ``agent`` / ``world`` cannot connect to the router, ``router``
#: cannot listen on its endpoint (port in use)
NO_BUS = 4
#: interrupted by SIGINT / SIGTERM; everything was still stopped and the outputs written
INTERRUPTED = 130

#: every code with its one-line meaning (README.md and docs/run.md print this table)
TABLE = {
    OK: "ok (shoal run: formation complete and every process exited 0)",
    FAIL: "failure (a stage timed out, a process died or exited non-zero, outputs not written)",
    INPUT: "bad input: flag, scenario key, override, fault spec, file or id",
    NOT_CONVERGED: "ran cleanly, but the formation was not complete by run.max_sim_s",
    NO_BUS: "cannot connect to the router (agent, world) / cannot listen (router)",
    INTERRUPTED: "interrupted (SIGINT / SIGTERM); everything stopped, outputs written",
}
