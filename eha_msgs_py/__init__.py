"""The ROS-facing side shared by the EHA nodes: topic contract, parameters, diagnostics."""
