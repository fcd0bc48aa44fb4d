"""Where the operator's tools find the bridge, and who they are on its link, by default.

Kept apart from the client so that building the command line (``lavlink threat --help``) imports
no MAVLink code: these values are all the parsers need.
"""

from __future__ import annotations

import os

DOCUMENTED_CONNECT = "udpout:127.0.0.1:14560"  # the bridge's documented listen port (docs/operator.md)
CONNECT_VARIABLE = "LAVLINK_CONNECT"           # a bridge elsewhere: set once instead of --connect each time
DEFAULT_CONNECT = os.environ.get(CONNECT_VARIABLE) or DOCUMENTED_CONNECT
DEFAULT_SYSID = 255                            # a ground station's usual system id
OPERATOR_LINK_ID = 7                           # our signing link id (streams are per link id, system, component)
DEFAULT_TIMEOUT_S = 30.0                       # how long a command waits for its cycle (planning and upload)
