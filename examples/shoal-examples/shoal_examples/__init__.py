"""Two example plugins for shoal (docs/plugins.md in the shoal repository):

* :class:`shoal_examples.wedge.Wedge` - a ``pattern.kind``: a V (wedge) formation;
* :class:`shoal_examples.displacement.Displacement` - a ``strategy.controller``: plain
  displacement-based consensus with inverse-distance weights.

Installed, they are also the entry points ``wedge`` (group ``shoal.patterns``) and
``displacement`` (group ``shoal.controllers``).
"""
