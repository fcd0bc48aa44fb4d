"""``lavlink demo``: the main job end to end on this machine (the SITL vehicle, the bridge, a threat feed)."""
