"""The device layer: one reader per wire of the kart, and the wires' protocols (docs/devices.md).

Every reader is a :class:`~av4ev_cli.links.wire.Wire`: it owns its port and its thread, hands what it
reads to its listeners (``add_listener``) and keeps one :class:`~av4ev_cli.links.wire.WireStats`.

* :mod:`.mcs_link` -- the MCS's serial link (reports in, commands out); protocol :mod:`.mcs_protocol`
* :mod:`.gnss_link` -- the GNSS receiver: serial NMEA (+ HDT/HRP) or gpsd, over :mod:`av4ev_cli.gnss.sources`
* :mod:`.imu_link` -- the BNO055 on its UART; protocol :mod:`.bno055_protocol`
* :mod:`.camera_link` -- the camera (``cv2.VideoCapture``)
* :mod:`.can_link` -- the CAN bus (python-can); :mod:`.can_bus` opens buses and logs, :mod:`.can_stats`
  and :mod:`.can_monitor` count it, :mod:`.dbc` holds the DBC
* :mod:`.selftest` -- the actuator self-test over the MCS and CAN links

Users: ``drive --backend kart`` (drive/kart_backend.py, drive/kart_pose.py), ``preflight`` (observers on
the links), ``can-monitor``, ``can-selftest``, ``record-waypoints`` (its live receiver). Nothing here
imports drive/, preflight/ or cli/; gnss/ never imports links/.
"""
