"""Example inputs for ``shoal plan`` (``positions-10.json`` / ``.csv``): package data only."""
