"""The problem as asked: the one YAML reader, the expression language, the input limits,
obstacle shapes, the solver schema, the problem value and the settings resolved from it.
"""
