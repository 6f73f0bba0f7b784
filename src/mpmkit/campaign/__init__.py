"""Monte Carlo campaigns: random mismatches, both methods, local pool or Dask, resumable."""

from mpmkit.campaign._campaign import (
    CampaignIncomplete,
    CampaignInterrupted,
    connect_scheduler,
    plan,
    run_campaign,
    run_tasks,
)
from mpmkit.campaign._draw import UNCERTAINTY, CaseSpec, draw_case, truth_of
from mpmkit.campaign._report import CampaignReport, campaign_report, report_file
from mpmkit.campaign._run import run_case
from mpmkit.campaign._settings import CampaignSettings, check_campaign
from mpmkit.campaign._store import campaign_summary, read_campaign, signature

__all__ = [
    "UNCERTAINTY",
    "CampaignIncomplete",
    "CampaignInterrupted",
    "CampaignReport",
    "CampaignSettings",
    "CaseSpec",
    "campaign_report",
    "campaign_summary",
    "check_campaign",
    "connect_scheduler",
    "draw_case",
    "plan",
    "read_campaign",
    "report_file",
    "run_campaign",
    "run_case",
    "run_tasks",
    "signature",
    "truth_of",
]
