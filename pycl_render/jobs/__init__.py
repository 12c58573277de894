"""The job loop every front end runs: scene files and overrides become
jobs (one frame and one output each); they run in one process (loop.py)
or on a Dask cluster (cluster.py) through the same steps; batch.py holds
what a batch on the command line needs around them."""
