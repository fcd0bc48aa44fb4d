"""``module load lavlink.mavproxy`` in MAVProxy: the lavlink operator module
(:mod:`lavlink.operator.mavproxy`). MAVProxy's loader imports this dotted path and calls ``init``."""

from lavlink.operator.mavproxy import init

__all__ = ["init"]
