"""lavlink's simulated peers: the SITL fixed-wing vehicle (``vehicle``), its flight model
(``flight``) and autopilot profiles (``profiles``), a threat feed (``feed``) and a lossy UDP proxy
(``lossy``).

In the repository this folder is the package ``sim`` (``python -m sim.vehicle --listen
udpin:127.0.0.1:14560``, ``python -m sim.lossy …``). Installed, the same folder is the package
``lavlink_sim`` (``python -m lavlink_sim.vehicle``), so that a project with a ``sim`` package of
its own keeps it: the pytest plugin (:mod:`lavlink.testing.plugin`) imports the SITL from there. Nothing
here runs on import.
"""
