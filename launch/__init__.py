"""shoal.launch: the launcher, in the order a run flows (docs/architecture.md "Launcher layout").

``cli`` (the ``shoal`` command) -> ``inputs`` (scenario files, fault grammar) -> ``processes``
(a multi-process run) or ``inproc`` (one process, virtual clock) -> ``analysis`` (record,
summary, checks, pictures); ``experiments`` run many of them; ``view`` shows one.
"""
