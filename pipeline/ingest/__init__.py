"""Ingest: every rig log of a campaign into the Parquet dataset.

- :mod:`~rigtwin.pipeline.ingest.batch`: ``ingest(manifest, dataset)``, the whole campaign, each
  log read, checked and written on its own (:class:`~rigtwin.pipeline.ingest.batch.LogResult`);
- one reader per log form behind the :class:`~rigtwin.pipeline.ingest.base.LogReader` protocol:
  :mod:`.bags` (rosbag2 sqlite3/MCAP, bare MCAP, ROS 1), :mod:`.csvtrio` (the EPOS logger's and
  the DAQ's CSV), :mod:`.files` (TDMS and free-form CSV channels);
- the channel mapping (:mod:`.channels`), unit conversions (:mod:`.convert`), fast message
  decoding (:mod:`.decode`), the DAQ clock's offset (:mod:`.clock`), checking, resampling and
  splitting (:mod:`.process`);
- ``rigtwin inspect`` (:mod:`.inspect`) and the two commands' command lines (:mod:`.cli`,
  :mod:`.inspect_cli`).

The package itself imports nothing, so ``rigtwin ingest --help`` stays light.
"""
