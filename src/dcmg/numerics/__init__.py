"""Numerical methods that know no model: matrices, roots and step control."""
