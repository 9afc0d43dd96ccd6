"""Bags in the rosbag2 format `ros2 bag` reads (MCAP or sqlite3), written and read with rosbags:
reading, writing and checking them (io), recovering a cut MCAP file (recovery) and the
reference bags of the paper's scenarios in bags/ (reference)."""


from eha_sim.bags.io import BagError, BagWriter, bag_index, check_recorded, read_messages, read_raw
from eha_sim.bags.recovery import recover
from eha_sim.bags.reference import bags_dir, load_run, trajectories

__all__ = [
    "BagError", "BagWriter", "bag_index", "bags_dir", "check_recorded", "load_run", "read_messages",
    "read_raw", "recover", "trajectories",
]
