"""Where fixes come from, one module per source behind one interface (:class:`base.Source`).

* :mod:`.serial` -- NMEA on a serial port (pyserial), reconnecting with backoff;
* :mod:`.file` -- a captured NMEA stream;
* :mod:`.gpsd` -- gpsd's JSON protocol, reconnecting with backoff;
* :mod:`.bag` -- NavSatFix / LocationFix messages (and AttEuler headings) of a recording: rosbag2 or MCAP;
* :mod:`.sim` -- the simulated RTK receiver of :mod:`av4ev_cli.gnss.receiver_model`.

Each opens with the source's own parameters and returns a :class:`Source`: iterate it for
items (a Fix, a SourceEvent or an idle tick ``None``), read its ``label`` and ``parser``,
``close()`` it. The modules that need a heavy library (pyserial, mcap) import it when opened.
"""

from av4ev_cli.gnss.sources.bag import LOCATIONFIX, NAVSATFIX, BagCounts, bag, fix_from_message
from av4ev_cli.gnss.sources.bag import ROLES as bag_roles
from av4ev_cli.gnss.sources.base import BACKOFF_S, CHUNK_BYTES, TICK_S, Item, Source, SourceEvent
from av4ev_cli.gnss.sources.file import MAX_NMEA_FILE_BYTES, nmea_file
from av4ev_cli.gnss.sources.gpsd import GPSD_DEFAULT, fix_from_tpv, gpsd, gpsd_capture, parse_host_port
from av4ev_cli.gnss.sources.serial import serial_port
from av4ev_cli.gnss.sources.sim import simulator

__all__ = ["BACKOFF_S", "BagCounts", "CHUNK_BYTES", "GPSD_DEFAULT", "LOCATIONFIX", "MAX_NMEA_FILE_BYTES", "NAVSATFIX",
           "TICK_S", "Item", "Source", "SourceEvent", "bag", "bag_roles", "fix_from_message", "fix_from_tpv", "gpsd",
           "gpsd_capture", "nmea_file",
           "parse_host_port", "serial_port", "simulator"]
