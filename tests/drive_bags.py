"""Bags as a real drive's recording writes them, with rosbags' own Writer (not this project's
recorder or BagWriter): the contract's topics from a headless run of a plant with changed
parameters, measured with noise, stamped on the drive's clock (any epoch, with jitter), filed by
receive time as `ros2 bag record` files them, with the sensors or rates a drive may lack."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from eha_controller import PositionController
from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.fit import excitation
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import controller_config
from eha_sim.solvers.plant import EhaPlant

TS = get_typestore(Stores.ROS2_JAZZY)
JointState = TS.types["sensor_msgs/msg/JointState"]
FluidPressure = TS.types["sensor_msgs/msg/FluidPressure"]
WrenchStamped = TS.types["geometry_msgs/msg/WrenchStamped"]
Float64 = TS.types["std_msgs/msg/Float64"]
Header = TS.types["std_msgs/msg/Header"]
Time = TS.types["builtin_interfaces/msg/Time"]
Wrench = TS.types["geometry_msgs/msg/Wrench"]
Vector3 = TS.types["geometry_msgs/msg/Vector3"]

EPOCH_NS = 1_767_225_600_000_000_000  # 2026-01-01 on a wall clock


def headless_run(truth, duration: float = 1.0, noise: dict | None = None, seed: int = 0) -> dict:
    """The columns of a closed-loop run of `truth` on the fit's excitation with a 10 kN load
    step halfway, the measured ones with white noise (seeded)."""
    tr = run_closed_loop(EhaPlant(truth), PositionController(controller_config({})), excitation,
                         Profile(kind="step", start=duration / 2, value=1e4), duration, 1e-3)
    rng = np.random.default_rng(seed)
    run = {k: np.array(tr[k]) for k in ("t", "voltage", "force", "p_acc", "current", "motor_angle")}
    run.update({k: tr[k] + rng.normal(0.0, s, len(tr[k])) for k, s in (noise or {}).items()})
    for k in ("position", "velocity", "motor_speed", "p1", "p2"):
        run.setdefault(k, np.array(tr[k]))
    return run


def _header(ns: int) -> Header:
    return Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="eha")


def write_drive_bag(path: Path, run: dict, epoch_ns: int = 0, latency_ns: int = 0,
                    jitter_ns: int = 0, seed: int = 0, velocity: bool = True,
                    piston_velocity: bool = True,
                    pressures: bool = True, force_every: int = 1, missing=(),
                    no_command=(), no_pressure=(), late: dict[int, int] | None = None,
                    commands=None, applied: bool = False,
                    storage: StoragePlugin = StoragePlugin.MCAP) -> Path:
    """The run as a drive's bag: tick k stamped epoch + k ms + a uniform jitter of up to
    +/-jitter_ns (the state, its pressures and the command answering it carry that stamp);
    each message filed at its stamp + latency_ns (the command a further latency_ns later, as
    the controller answers); without the velocity values (or the piston's alone: NaN, as a drive
without a piston velocity sensor fills it) or the pressure topics as asked; the
    force stamped at every `force_every`-th tick; nothing at the ticks `missing`, no command
    at the ticks `no_command`, no pressures at the ticks `no_pressure` (a sensor dropout), and
    the ticks of `late` stamped that many ns late (a real-time loop's overrun). With `commands`
    the voltage commands are those, not what the run applied; `applied`: what the run applied
    (voltage and force) on /eha/applied_input at every tick but the last, as the plant sends it."""
    rng = np.random.default_rng(seed)
    n = len(run["t"])
    stamps = epoch_ns + np.arange(n, dtype=np.int64) * 1_000_000
    if jitter_ns:
        stamps = stamps + rng.integers(-jitter_ns, jitter_ns + 1, n)
    for k, ns in (late or {}).items():
        stamps[k] += ns
    with Writer(path, version=9, storage_plugin=storage) as w:
        def conn(topic, cls):
            return w.add_connection(topic, cls.__msgtype__, typestore=TS)

        c_js, c_u = conn("/eha/joint_states", JointState), conn("/eha/voltage_command", JointState)
        c_a = conn("/eha/applied_input", JointState) if applied else None
        sent = run["voltage"] if commands is None else commands
        c_f, c_i = conn("/eha/external_force", WrenchStamped), conn("/eha/motor_current", Float64)
        c_p = {k: conn(f"/eha/{name}", FluidPressure) for k, name in (
            ("p1", "chamber1_pressure"), ("p2", "chamber2_pressure"),
            ("p_acc", "accumulator_pressure"))} if pressures else {}

        def put(c, msg, bag_ns):
            w.write(c, int(bag_ns), TS.serialize_cdr(msg, c.msgtype))

        for k in sorted(set(range(n)) - set(missing)):
            ns = int(stamps[k])
            vel = [run["velocity"][k] if piston_velocity else np.nan, run["motor_speed"][k]] \
                if velocity else []
            put(c_js, JointState(header=_header(ns), name=["piston", "motor"],
                                 position=np.array([run["position"][k], run["motor_angle"][k]]),
                                 velocity=np.array(vel, dtype=float), effort=np.array([], dtype=float)),
                ns + latency_ns)
            for key, c in (c_p.items() if k not in no_pressure else ()):
                put(c, FluidPressure(header=_header(ns), fluid_pressure=float(run[key][k]),
                                     variance=0.0), ns + latency_ns)
            put(c_i, Float64(data=float(run["current"][k])), ns + latency_ns)
            if k % force_every == 0:  # the load in force from this tick on
                put(c_f, WrenchStamped(header=_header(ns), wrench=Wrench(
                    force=Vector3(x=float(run["force"][k]), y=0.0, z=0.0),
                    torque=Vector3(x=0.0, y=0.0, z=0.0))), ns + latency_ns)
            if c_a is not None and k + 1 < n:  # sent with the next tick's state
                put(c_a, JointState(header=_header(ns), name=["piston", "motor"],
                                    position=np.array([], dtype=float), velocity=np.array([], dtype=float),
                                    effort=np.array([run["force"][k], run["voltage"][k]])),
                    int(stamps[k + 1]) + latency_ns)
            if k in no_command:
                continue
            put(c_u, JointState(header=_header(ns), name=["motor"], position=np.array([], dtype=float),
                                velocity=np.array([], dtype=float),
                                effort=np.array([sent[k]])), ns + 2 * latency_ns)
    return path
