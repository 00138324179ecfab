"""Monte Carlo campaigns: many drops over scenarios, seeds and setting variants, flown on
Ray, stored run by run in Parquet, summarised in the statistics airdrop engineers read."""

from .engine import CampaignCodeMismatch, CampaignEngineLost, CampaignInterrupted, CampaignResult, ResultStore, run_campaign
from .report import build_report
from .spec import CampaignError, CampaignSpec, RunSpec, Variant, load_campaign, parse_campaign
from .stats import campaign_stats, group_stats, paired_difference, radial_percentiles, wilson_interval

__all__ = ["CampaignCodeMismatch", "CampaignEngineLost", "CampaignError", "CampaignInterrupted", "CampaignResult", "CampaignSpec", "ResultStore", "RunSpec",
           "Variant", "build_report", "campaign_stats", "group_stats", "load_campaign", "paired_difference",
           "parse_campaign", "radial_percentiles", "run_campaign", "wilson_interval"]
