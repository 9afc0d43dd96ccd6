"""The `eha` command line and what it runs: scenarios headless and over ROS (cli, ros_run, with
the probe nodes that watch a run), figures (report), benchmarks (bench, ros_bench) and the
soak run (soak)."""

