"""Mobility sweeps: many headless runs over factors, on dask.distributed.

- :mod:`.spec` parses and validates a sweep file and expands it into runs
  (one flat parameter dict per run);
- :mod:`.run` runs one parameter dict headless (no ROS) into one metrics row,
  and a chunk of them as one Dask task;
- :mod:`.table` reads and writes the part files and the Parquet table;
- :mod:`.execute` drives the sweep on a Dask cluster (local or remote) with
  retries, resume and a progress bar;
- :mod:`.figures` draws the mobility map and the per-factor distributions.

``terrasim sweep SPEC.yaml --out DIR`` (:mod:`terrasim_ros.commands.sweep`)
is the command line.  This package imports no rclpy.
"""
