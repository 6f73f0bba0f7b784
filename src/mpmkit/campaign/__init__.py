"""Monte Carlo campaigns: random mismatches, both methods, local pool or Dask, resumable."""

from mpmkit.campaign._campaign import (
    CampaignIncomplete,
    CampaignInterrupted,
    campaign_summary,
    check_campaign,
    plan,
    read_campaign,
    run_campaign,
    signature,
)
from mpmkit.campaign._draw import UNCERTAINTY, CaseSpec, draw_case, truth_of
from mpmkit.campaign._report import CampaignReport, campaign_report, report_file
from mpmkit.campaign._run import run_case

__all__ = [
    "UNCERTAINTY",
    "CampaignIncomplete",
    "CampaignInterrupted",
    "CampaignReport",
    "CaseSpec",
    "campaign_report",
    "campaign_summary",
    "check_campaign",
    "draw_case",
    "plan",
    "read_campaign",
    "report_file",
    "run_campaign",
    "run_case",
    "signature",
    "truth_of",
]
