"""The kart's wires: one protocol module each (MCS serial link, CAN bus and its DBC)."""
