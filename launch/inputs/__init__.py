"""What a run is given: scenario files (name or path, ``--set`` overrides, the resolved
``scenario.json``) and the ``--fault`` grammar with the faults' timing."""
