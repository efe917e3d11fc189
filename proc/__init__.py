"""``shoal.proc``: process plumbing shared by every ``shoal`` process (signals, the stop flag).

The launcher, the world and the agents may import it; it imports none of them, and the
sans-IO core (``src/shoal``) never imports it (signals are IO).
"""
