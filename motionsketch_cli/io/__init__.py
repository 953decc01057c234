"""The outside world: atomic files, the compile cache, the HDF5 store and result summaries.
"""
