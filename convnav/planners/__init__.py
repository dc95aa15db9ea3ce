"""Planners that write convnav-plan/1 plans."""
