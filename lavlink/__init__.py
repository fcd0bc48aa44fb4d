"""lavlink: a MAVLink mission-planning bridge for loitering air vehicles.

The planner (``lavlink.plan``) is pure computation; the MAVLink layer (``lavlink.mavlink``) owns the
links' sockets and reader threads; the bridge (``lavlink.bridge``) joins them and runs its own world
and mission threads.

Importing lavlink changes nothing outside it: no environment variable is set and pymavlink's
global dialect is left alone (the links speak MAVLink 2 through the shipped lavlink dialect, see
``lavlink.mavlink.dialect``), so a program or test suite that also uses pymavlink directly keeps
whatever it chose.
"""

__version__ = "0.1.0"
