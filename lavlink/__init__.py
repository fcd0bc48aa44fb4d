"""lavlink: a MAVLink mission-planning bridge for loitering air vehicles.

The planner (``lavlink.plan``) is pure computation; the MAVLink layer (``lavlink.mavlink``) owns every
socket and thread; the bridge joins them.
"""

__version__ = "0.1.0"
