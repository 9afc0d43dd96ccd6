"""The topic contract of the EHA nodes (names, types, units, QoS, conversions)."""
