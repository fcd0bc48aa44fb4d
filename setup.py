"""Package discovery that pyproject.toml cannot express (everything else is in pyproject.toml).

The repository keeps the SITL vehicle in its top-level ``sim/`` folder, where ``python -m
sim.vehicle`` runs it. A top-level package called ``sim`` is a name many projects use for their
own simulators, so what lavlink installs under an unambiguous name is ``lavlink_sim`` (the same
folder): the pytest plugin's ``sitl_vehicle`` fixture imports it from there.

Only ``lavlink_sim`` is installed: lavlink's own code and tests import it by that name, and
``python -m sim.vehicle`` keeps working from the repository's root (the folder is on the path there).
"""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["lavlink", "lavlink.*"]), "lavlink_sim"],
    package_dir={"lavlink_sim": "sim"},
)
