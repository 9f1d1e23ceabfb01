"""Batch and farm rendering: a render job planned once (session.py), chunks of it on a
Dask cluster (dask_farm.py) and chunk commands / an Open Job Description template for
queues (plan.py)."""
