"""Parameter sweeps: the plan of runs, one run, the summary and the Dask engine.
"""
