"""The ROS 2 nodes of eha_sim, thin shells around the core: the plant (plant_node, with its
lockstep handshake and real-time tick loop as pure state machines in lockstep and realtime),
the load (load_node), the bag recorder (recorder_node) and player (player_node). Each module's
`main` is an installed command; importing this package imports no rclpy."""

