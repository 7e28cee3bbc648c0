"""Campaigns: many firmware-in-the-loop runs over a parameter space, on Dask.

A campaign file (:mod:`.spec`) names a base scenario, the axes to vary and the pass/fail
criteria (:mod:`.criteria`); :mod:`.design` expands it into one typed config per run;
:mod:`.engine` runs them as Dask tasks on a cluster (:mod:`.cluster`) and writes one row per
run into a Parquet dataset (:mod:`.table`, :mod:`.rows`); :mod:`.report` draws the report.
The engine imports no mode: the task function that runs a config is handed to it (it lives
in :mod:`hil_bridge.commands.campaign_task`). See docs/campaigns.md.
"""
