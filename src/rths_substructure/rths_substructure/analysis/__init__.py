"""Offline analysis of a recorded run: metrics per segment, loop timing, reports and figures."""
