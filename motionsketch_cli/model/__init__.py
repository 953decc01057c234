"""The numeric contract every backend implements (numpy only): the Model base class, the
metric's connection, the projector form and the rank measures.
"""
