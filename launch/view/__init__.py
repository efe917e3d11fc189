"""The live view and replay of a run in the browser (docs/run.md "Watching a run").

``hub`` turns bus messages into page updates, ``server`` serves the page and its
WebSocket (aiohttp, 127.0.0.1 only), ``live`` attaches both to ``shoal run --view``,
``replay`` is ``shoal view DIR``, ``foxglove`` adds Foxglove's scene topics to run.mcap.
"""
