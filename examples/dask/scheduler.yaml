# Dask settings for the scheduler of a study cluster, read by `dask scheduler` when started as
#   DASK_CONFIG=examples/dask dask scheduler
# (the local cluster of `app.py --study` applies the same itself).
distributed:
  scheduler:
    # How many tasks the scheduler hands a worker per thread ahead of time. Dask's 1.1 gives a
    # single-threaded worker a second run queued behind the running one, so a study's last two
    # runs can wait one behind the other while another worker idles. 1.0: one run per thread.
    worker-saturation: 1.0
