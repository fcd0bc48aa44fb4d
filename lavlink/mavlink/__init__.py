"""lavlink's MAVLink layer: mission transfer (sans-IO machines and their link driver), the lavlink
dialect, mission items and WPL files, and tlogs.

- :mod:`~lavlink.mavlink.transfer`: :class:`MissionClient`, :class:`MissionServer`, events, config
- :mod:`~lavlink.mavlink.link`: :class:`MavLink` (socket + reader thread), :class:`MissionLink`
- :mod:`~lavlink.mavlink.items`: :class:`MissionItem`, :class:`MissionType`, QGC WPL 110
- :mod:`~lavlink.mavlink.result`: :class:`MissionResult`
- :mod:`~lavlink.mavlink.dialect`: ``load()`` the lavlink dialect, ``mavutil()`` with MAVLink 2
- :mod:`~lavlink.mavlink.tlog`: :class:`TlogWriter` and the record format (the reader is
  :class:`lavlink.replay.tlog_reader.TlogReader`)

Importing this package imports nothing heavy; import the submodules you need.
"""
