"""Robustness campaigns: many perturbed missions flown in one process each (``auv-campaign``; docs/campaign.md)."""
import gcs  # noqa: F401  (MAVLINK20 / MAVLINK_DIALECT before pymavlink is imported)
