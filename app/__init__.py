"""Reachable tubes of parachute-descending reentry capsules."""
