"""The symbolic backend: constraints, fields and mechanics as expressions, compiled by sympy
to numpy (and C) code.
"""
