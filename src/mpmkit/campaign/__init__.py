"""Monte Carlo campaigns: random mismatches, both methods, local pool or Dask, resumable."""

from mpmkit.campaign._campaign import plan, read_campaign, run_campaign
from mpmkit.campaign._draw import UNCERTAINTY, CaseSpec, draw_case, truth_of
from mpmkit.campaign._report import CampaignReport, campaign_report
from mpmkit.campaign._run import run_case

__all__ = [
    "UNCERTAINTY",
    "CampaignReport",
    "CaseSpec",
    "campaign_report",
    "draw_case",
    "plan",
    "read_campaign",
    "run_campaign",
    "run_case",
    "truth_of",
]
