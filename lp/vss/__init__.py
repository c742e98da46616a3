"""Seed 000 (Breuers, the Eindhoven Vision Survey System): the knowledge base of object models and
Geometrical Reconstruction (GR) by production rules, which gives the adjustment its start.

- :mod:`lp.vss.knowledge`: the object model (structure, relations, set-parameters, permutations, and
  lp's dimension and vertex blocks), the records every other module of the package reads;
- the readers of the seed's ``model.opc`` and of the TOML form, the model → polyhedron bridge, the
  interpretation planes, the facts, rules and engine of GR, and GR → GM (docs/vss.md).

Submodules are imported by name (``from lp.vss import knowledge``); this package imports none of
them.
"""
