"""Missions: planned routes as MAVLink mission items and as QGC WPL files."""
