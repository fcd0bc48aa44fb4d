"""Package discovery that pyproject.toml cannot express (everything else is in pyproject.toml).

The repository keeps the SITL vehicle in its top-level ``sim/`` folder, where ``python -m
sim.vehicle`` runs it. A top-level package called ``sim`` is a name many projects use for their
own simulators, so what lavlink installs under an unambiguous name is ``lavlink_sim`` (the same
folder): the pytest plugin's ``sitl_vehicle`` fixture imports it from there.

For now ``sim`` is installed as well, because ``lavlink demo`` and ``lavlink bench mission|bridge``
still import ``sim.…``; drop it from ``package_dir`` (and ``"sim"`` from ``packages``) once they
import ``lavlink_sim``.
"""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["lavlink", "lavlink.*"]), "lavlink_sim", "sim"],
    package_dir={"lavlink_sim": "sim", "sim": "sim"},
)
