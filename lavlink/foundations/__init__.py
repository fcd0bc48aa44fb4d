"""Foundations: geodesy, settings files, progress lines, bounded waits, counted logs, task fan-out.

The bottom layer: nothing here imports any other part of lavlink."""
