"""C acceleration that knows no model: the C sources, their build and the ctypes drivers.
"""
