"""lavlink's MAVLink layer: mission transfer (sans-IO machines and their link driver), the lavlink
dialect, mission items and WPL files, and tlogs.

- :mod:`~lavlink.mavlink.transfer`: what the machines share (config, events, :class:`Step`)
- :mod:`~lavlink.mavlink.client`: :class:`MissionClient`, the sans-IO transfer client (a table per operation;
  the operations in :mod:`~lavlink.mavlink.upload_work`, :mod:`~lavlink.mavlink.download_work`,
  :mod:`~lavlink.mavlink.command_work`, their base in :mod:`~lavlink.mavlink.work`)
- :mod:`~lavlink.mavlink.flight_check`: after ACCEPTED, will the vehicle fly it? (PX4's navigator)
- :mod:`~lavlink.mavlink.px4_wire`: PX4's EVENT, MISSION_CURRENT ids and bytewise parameters, decoded
- :mod:`~lavlink.mavlink.px4_items`: the items PX4's mission manager takes, and what it hands back
- :mod:`~lavlink.mavlink.server`: :class:`MissionServer`, the vehicle's side, with ArduPilot/PX4 behaviours
- :mod:`~lavlink.mavlink.autopilot`: what differs between ArduPilot and PX4 (modes, home at seq 0)
- :mod:`~lavlink.mavlink.link`: :class:`MavLink` (a transport + its reader thread)
- :mod:`~lavlink.mavlink.operations`: :func:`drive` (a machine over a link), :class:`MissionLink`
- :mod:`~lavlink.mavlink.transport`: UDP, TCP and serial transports; :class:`LinkError`
- :mod:`~lavlink.mavlink.items`: :class:`MissionItem`, :class:`MissionType`, QGC WPL 110
- :mod:`~lavlink.mavlink.result`: :class:`MissionResult`
- :mod:`~lavlink.mavlink.statustext`: long STATUSTEXTs as MAVLink 2 chunks, and back
- :mod:`~lavlink.mavlink.dialect`: ``load()`` the shipped lavlink dialect (no process-wide effect)
- :mod:`~lavlink.mavlink.tlog`: :class:`TlogWriter` and the record format (the reader is
  :class:`lavlink.replay.tlog_reader.TlogReader`)

Importing this package imports nothing heavy; import the submodules you need.
"""
