"""Studies over many runs of the in-process mock (docs/sweeps.md).

- ``sweep``: the runs a sweep file asks for, flown on Dask, one Parquet row each.
- ``report``: what a sweep's results say, per controller and axis value (tables, box plots).
- ``tune``: an Optuna study over a controller's gains, its trials flown like a sweep's runs.

It flies runs through ``gcs.run`` and nothing below imports it.
"""
