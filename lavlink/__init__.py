"""lavlink: a MAVLink mission-planning bridge for loitering air vehicles.

The planner (``lavlink.plan``) is pure computation; the MAVLink layer (``lavlink.mavlink``) owns every
socket and thread; the bridge joins them.
"""

import os

# pymavlink picks its wire protocol from this variable when it is first imported, and MAVLink 1
# silently drops mission_type (a fence upload arrives as a mission). lavlink speaks MAVLink 2 only,
# so it is set here, before anything in the package can import pymavlink.
os.environ.setdefault("MAVLINK20", "1")

__version__ = "0.1.0"
