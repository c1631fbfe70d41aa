"""Studies: sweeps of headless runs on Dask, resumable, with results tables and robustness maps.

``spec`` reads a study file into runs, ``runs`` is what a worker does with one, ``store`` keeps
finished runs on disk, ``engine`` runs the missing ones on a Dask cluster, ``results`` and
``plots`` write results.csv, study.json and the figures, ``machine`` names the machine a run was
computed on, ``cli`` is ``app.py --study``
(design.md §15).
"""
