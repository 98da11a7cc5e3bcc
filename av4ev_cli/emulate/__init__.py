"""The software kart for tests and rehearsals: MCS serial pty, SLCAN pty, the plant, faults."""
