"""Log-driven replanning replay: ``lavlink replay LOG.tlog``."""
