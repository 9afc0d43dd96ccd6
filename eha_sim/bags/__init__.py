"""Bags in the rosbag2 format `ros2 bag` reads (MCAP or sqlite3), written and read with rosbags:
reading, writing and checking them (io), recovering a cut MCAP file (recovery) and the
reference bags of the paper's scenarios in bags/ (reference)."""


from eha_sim.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "eha_sim.bags.io": ("BagError", "BagWriter", "bag_index", "check_recorded", "read_messages",
                        "read_raw"),
    "eha_sim.bags.recovery": ("recover",),
    "eha_sim.bags.reference": ("bags_dir", "load_run", "load_runs", "trajectories"),
})
