"""The committed reference bags (bags/, made by `eha bags`) against a fresh headless run, and
read by an independent reader (mcap + mcap-ros2-support)."""

import numpy as np
import pytest

from eha_sim.bags.reference import bag_specs, bags_dir, trajectories
from eha_sim.experiments.scenarios import load_scenarios, run_scenario

SPECS = bag_specs()
SCENARIOS = load_scenarios()
# The lockstep loop over topics equals the headless loop bit for bit; the tolerances leave
# room only for a different processor's last bits.
TOL_X_M, TOL_P_PA = 1e-9, 1.0


@pytest.mark.parametrize("name", sorted(SPECS))
def test_scenario_reproduces_its_reference_bag(name):
    spec = SPECS[name]
    s = SCENARIOS[spec["scenario"]]
    from_bag = trajectories(bags_dir() / name, s)
    fresh = run_scenario(s)
    for run in spec["runs"]:
        bag = from_bag["" if len(spec["runs"]) == 1 else run]
        now = fresh[run]
        assert len(bag["t"]) == len(now["t"])  # every tick recorded
        assert np.array_equal(bag["t"], now["t"])
        assert np.abs(bag["position"] - now["position"]).max() <= TOL_X_M
        assert np.abs(bag["p1"] - now["p1"]).max() <= TOL_P_PA
        assert np.abs(bag["p2"] - now["p2"]).max() <= TOL_P_PA
        assert np.abs(bag["voltage"][:-1] - now["voltage"][:-1]).max() <= 1e-9
        assert np.array_equal(bag["force"], now["force"])


@pytest.mark.parametrize("name, run", [(n, r) for n in sorted(SPECS) for r in SPECS[n]["runs"]])
def test_reference_bag_reads_with_the_mcap_library(name, run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    spec = SPECS[name]
    prefix = "" if len(spec["runs"]) == 1 else f"/{run}"
    ticks = round(SCENARIOS[spec["scenario"]].duration * 1000) + 1
    files = list((bags_dir() / name).glob("*.mcap"))
    assert len(files) == 1
    with files[0].open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        types = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        assert types[f"{prefix}/eha/joint_states"] == "sensor_msgs/msg/JointState"
        assert types[f"{prefix}/eha/chamber1_pressure"] == "sensor_msgs/msg/FluidPressure"
        assert types[f"{prefix}/eha/voltage_command"] == "sensor_msgs/msg/JointState"
        assert types[f"{prefix}/eha/external_force"] == "geometry_msgs/msg/WrenchStamped"
        counts = {summary.channels[cid].topic: n
                  for cid, n in summary.statistics.channel_message_counts.items()}
        # every tick (a tick sent again while the loop started is recorded again)
        assert ticks <= counts[f"{prefix}/eha/joint_states"] <= ticks + 5
        assert ticks <= counts[f"{prefix}/eha/chamber2_pressure"] <= ticks + 5
        p1 = [d.fluid_pressure for _, _, _, d in
              reader.iter_decoded_messages(topics=[f"{prefix}/eha/chamber1_pressure"])]
        p2 = [d.fluid_pressure for _, _, _, d in
              reader.iter_decoded_messages(topics=[f"{prefix}/eha/chamber2_pressure"])]
    assert ticks <= len(p1) <= ticks + 5 and p1[0] == pytest.approx(1.0e6)
    if name == "refeeding":
        assert max(p1) > 10e6  # the load step is in the bag
        # the linear model's low side goes below 0 Pa absolute, the refeeding circuit's does not
        assert (min(p2) < 0) == (run == "linear")
