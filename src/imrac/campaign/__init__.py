"""Robustness campaigns: Monte Carlo over perturbed plants, chunked, on a process pool or Dask."""

from ._core import DISTRIBUTIONS, CampaignError, CampaignSpec, run_chunk, summarise
from ._run import CampaignResult, run_campaign, summary_markdown

__all__ = [
    "DISTRIBUTIONS",
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "run_campaign",
    "run_chunk",
    "summarise",
    "summary_markdown",
]
