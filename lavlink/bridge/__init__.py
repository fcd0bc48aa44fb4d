"""The bridge: ingestion into one world model, background replanning, mission upload, reporting.

It is the one place that joins the world model, the planner and the mission transfer.
"""
