"""The multi-process ``shoal run``: launch plan, credentials and TLS, the supervisor of child
processes, the launcher's zenoh session and recorder, process faults."""
