"""A campaign of repetitions: discovery, parallel processing, aggregation (thesis IV.4, IV.6, IV.7).

A campaign is a folder of experiment files, one per repetition, whose ``name`` gives the
configuration and the repetition (``Sh1W1r2.5-rep3``: Shields level 1, width level 1, size ratio
2.5, repetition 3; thesis Table IV.1). ``*.toml`` in the folder and ``*/*.toml`` one level below are
found; alternatively a ``campaign.csv`` table (columns ``experiment`` and optionally
``configuration``, ``repetition``; paths relative to the table) lists them explicitly.

``process_campaign`` processes every recording that has no finished run yet into
``OUT/runs/<name>/`` (resumable; ``force`` redoes them), in parallel over local processes or on a
Dask distributed cluster, then writes ``OUT/campaign.csv`` (one row per repetition),
``OUT/configurations.csv`` (aggregates per configuration), ``OUT/campaign_summary.json``, the
campaign figures and ``OUT/report.html``. A broken experiment file or a failing recording does not
stop the others: it is reported by name in ``CampaignResult.failed``.

Modules: :mod:`flume.campaign.discovery` (experiment files, names), :mod:`flume.campaign.execution`
(local pool and Dask, resumption, outputs), :mod:`flume.campaign.aggregate` (tables, statistics per
configuration); this package re-exports their public API.
"""

from flume.campaign.aggregate import (
    DEFAULT_DEPTH_WINDOWS_DS,
    LINEAR_R2_MIN,
    aggregate,
    campaign_table,
    overall_slope,
)
from flume.campaign.discovery import CampaignEntry, discover, parse_configuration, parse_name
from flume.campaign.execution import CampaignResult, process_campaign

__all__ = [
    "DEFAULT_DEPTH_WINDOWS_DS",
    "LINEAR_R2_MIN",
    "CampaignEntry",
    "CampaignResult",
    "aggregate",
    "campaign_table",
    "discover",
    "overall_slope",
    "parse_configuration",
    "parse_name",
    "process_campaign",
]
