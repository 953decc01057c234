"""The faces: the ``msketch`` command, its report tables and its figures.
"""
