# Dask settings for the workers of a study cluster, read by `dask worker` when started as
#   DASK_CONFIG=examples/dask dask worker tcp://HOST:8786 --nthreads 1
# (the local cluster of `app.py --study` applies the same two itself).
distributed:
  worker:
    profile:
      # The statistical profiler samples the running task every 10 ms for the dashboard's
      # profile page; it cost a run 19 % of its time. The numbers are the same either way.
      enabled: false
  nanny:
    pre-spawn-environ:
      # Dask sets glibc's MALLOC_TRIM_THRESHOLD_ to 65536 for its workers; any value fixes the
      # mmap threshold at 128 KiB, and a run's large arrays are then faulted in afresh each
      # time (8 % of a run's time). null leaves it out of the worker's environment.
      MALLOC_TRIM_THRESHOLD_: null
