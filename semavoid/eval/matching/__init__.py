"""Matching features: the matcher interface and registry (:mod:`.matchers`), mutual nearest neighbours
(:mod:`.mnn`) and LightGlue (:mod:`.lightglue`, imported when the registry is first read)."""
