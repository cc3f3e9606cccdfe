"""The modules behind :mod:`ride_sim.bags` (import from there): writer, reader, salvage of
damaged files, repair, the JointState fast path, the type store."""
