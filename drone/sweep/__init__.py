"""Monte Carlo robustness campaigns (`drone sweep`): envelope, runner (process / Ray), report."""

from drone.sweep.campaign import BACKENDS, SweepConfig, config_dict, flight_config, run_campaign, run_flight
from drone.sweep.envelope import NAMES, VARIATIONS, draw, flight_seed, parse_vary
from drone.sweep.report import plot, summarize, table, write_json

__all__ = ["BACKENDS", "NAMES", "VARIATIONS", "SweepConfig", "config_dict", "draw", "flight_config",
           "flight_seed", "parse_vary", "plot", "run_campaign", "run_flight", "summarize", "table",
           "write_json"]
