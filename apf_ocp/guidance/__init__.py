"""Guidance laws: each is a callable ``law(t, x) -> u`` built from a compiled Model."""
