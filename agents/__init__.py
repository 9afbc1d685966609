"""Tuners for the DroopTuning environments, all behind SB3's ``predict`` protocol."""

from agents.base import Agent, Observation, unpack
from agents.esc import AdaptiveRelayESC, PerturbationESC, RelayESC
from agents.fixed import FixedGain, Oracle

__all__ = ["Agent", "Observation", "unpack", "RelayESC", "AdaptiveRelayESC", "PerturbationESC", "FixedGain",
           "Oracle"]
