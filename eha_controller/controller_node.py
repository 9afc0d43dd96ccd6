"""ROS 2 node `eha_controller`: fixed or gain-variable PID on eha/position_command (in its
namespace; the joints it reads and commands carry joint_prefix).

It answers each new /eha/joint_states with one voltage command stamped like that state (a
state it has answered already gets the same answer again), so in lockstep the plant knows
which tick a command is for. Gains, limits, mode, rate and the scripted setpoint can be
changed while it runs; an invalid value is refused with its reason and the old one stays.
"""

from __future__ import annotations

import math
import sys
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from eha_msgs_py import contract
from eha_msgs_py.diagnostics import OK, WARN, Status, publish_status
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import WarnOnce, declare_section, params_files
from eha_msgs_py.priority import REFUSED, process_priority
from eha_msgs_py.silence import SilentInputs
from eha_sim.experiments.profiles import Profile, profile_texts
from eha_sim.model.params import load_params, node_section, read_ros_file, texts
from eha_sim.model.rules import Rule, check_rules, number

from .pid import (
    CONTROLLER_NODE_KEYS,
    CONTROLLER_NODE_RULES,
    PID_RULES,
    SETPOINT,
    GainError,
    PidConfig,
    PositionController,
)
from .shaping import CommandShaper
from .timeline import Timeline, on_wall_clock, stale

SWITCH_NS = 1_000_000_000  # after `_newest_only`, states by the old subscription come this long
RESTART_ONLY = ("joint_prefix",)  # fixed while the node runs: the joints it reads and commands


def actuator_rules(files=()) -> dict[str, Rule]:
    """The rules of the limits that the actuator driven sets: a setpoint clamped inside its end
    stops, a voltage within its supply; from the `eha_plant` section of the last params file
    given that has one (the one the plant reads), else config/eha.yaml's."""
    source = next((f for f in reversed(list(files)) if "eha_plant" in read_ros_file(f)), None)
    plant = load_params(source)
    half, supply = plant.stroke / 2, plant.supply_voltage
    return {"position_limit": (number(lambda x: 0 < x < half),
                               f"> 0 and < {half:g} m (inside the end stops, eha_plant stroke/2)"),
            "output_limit": (number(lambda x: 0 < x <= supply),
                             f"> 0 and <= {supply:g} V (eha_plant supply_voltage)")}


def _law(values: dict) -> PidConfig:
    """The control law's settings among the node's (flat, dotted) parameters."""
    return PidConfig.from_dict({k: v for k, v in values.items()
                                if k.split(".")[0] not in CONTROLLER_NODE_KEYS})


class ControllerNode(Node):
    """`limits`: the rules of the actuator's limits (`actuator_rules`; default: from the
    params files among the node's cli_args)."""

    def __init__(self, limits: dict[str, Rule] | None = None, **kwargs) -> None:
        super().__init__("eha_controller", **kwargs)
        self.limits = limits or actuator_rules(params_files(kwargs.get("cli_args")))
        self.warn_once = WarnOnce(self.get_logger())
        section, notes = node_section("eha_controller")
        setpoint_notes, setpoint_rules = profile_texts(SETPOINT, "m")
        self.values, self.unknown_parameters = declare_section(
            self, section, {**notes, **setpoint_notes},
            {**texts({**CONTROLLER_NODE_RULES, **PID_RULES, **self.limits}), **setpoint_rules})
        self.shaper: CommandShaper | None = None
        self._apply(self.values)
        self.controller = PositionController(_law(self.values))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pub = contract.publisher(self, contract.VOLTAGE_COMMAND)
        self.silence = SilentInputs()
        # every state in turn (lockstep, a bag replayed); once the states are on the wall
        # clock (a real-time plant) the newest only: `_newest_only`
        self._states = self._subscribe_states(contract.QOS, self._on_state)
        self._newest, self._switched_ns = False, -SWITCH_NS
        self._backlog = None  # the subscription of every state, while the newest-only one starts
        self.priority: bool | None = None  # real-time priority granted (None: not asked, or hosted)
        contract.subscription(self, contract.POSITION_COMMAND, self._on_command)
        self.command: float | None = None
        self.timeline = Timeline()
        self._acted: int | None = None  # the stamp of the last state acted on
        self._last_msg = None
        self.counts = {"states": 0, "commands": 0, "rejected": 0, "clamped": 0, "repeated": 0,
                       "held": 0, "dropouts": 0, "stale": 0}
        publish_status(self, self.status)
        kind = self.setpoint_profile.kind
        self.get_logger().info(
            f"{self.controller.config.mode} PID: answers each state on "
            f"{self.resolve_topic_name(contract.relative(contract.JOINT_STATES))} "
            f"({self.joints[0]}) on {self._pub.topic_name}; setpoint "
            + (f"scripted ({kind})" if kind != "off" else
               f"from {self.resolve_topic_name(contract.relative(contract.POSITION_COMMAND))}"))

    def _apply(self, values: dict) -> None:
        """Take the node's own settings (rate, scripted setpoint); nothing changes on error."""
        rate = check_rules(values, CONTROLLER_NODE_RULES)["rate"]
        check_rules(values, self.limits)
        profile = Profile.under(values, SETPOINT)
        self.period, self.setpoint_profile = 1.0 / rate, profile
        self.joints = contract.joint_names(values["joint_prefix"])
        shaper = CommandShaper(values["command_rate_limit"], values["command_accel_limit"])
        if self.shaper is not None and self.shaper.position is not None:
            shaper.reset(self.shaper.position)  # limits changed while it runs: from where it is
        self.shaper = shaper

    def _on_set_parameters(self, params) -> SetParametersResult:
        ours = {p.name: p.value for p in params if p.name in self.values}  # not use_sim_time
        if not ours:
            return SetParametersResult(successful=True)
        fixed = [k for k in RESTART_ONLY if k in ours and ours[k] != self.values[k]]
        if fixed:
            return SetParametersResult(successful=False, reason=(
                f"{fixed}: fixed while {self.get_name()} runs; restart the node"))
        candidate = {**self.values, **ours}
        try:
            law = _law(candidate)
            self._apply(candidate)
        except (GainError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.values = candidate
        self.controller.config = law  # the integral and filter states carry on
        return SetParametersResult(successful=True)

    def _on_command(self, msg) -> None:
        if not math.isfinite(msg.data):
            self.counts["rejected"] += 1
            self.warn_once("command", f"non-finite position command refused: {msg.data!r}")
            return
        self.counts["commands"] += 1
        limit = self.values["position_limit"]
        if abs(msg.data) > limit:
            self.counts["clamped"] += 1
            self.warn_once("clamp", f"position command {msg.data!r} m clamped to the stroke "
                            f"end +/-{limit} m")
        self.command = min(max(msg.data, -limit), limit)

    def _subscribe_states(self, qos, callback):
        return self.silence.subscribe(self, contract.subscription, contract.JOINT_STATES,
                                      callback, qos=qos, raw=True)

    def _newest_only(self, now_ns: int) -> None:
        """States on the wall clock: a real-time loop, in which a state answered late is
        applied late (the loop closes over the delay) and a backlog after a stall of this
        process or under load would be worked through state by state: from here the
        subscription keeps the newest state only. The one of every state goes once the new
        one delivers (a new reader takes a moment to match: no gap meanwhile); a state that
        comes by both is acted on once. The node's threads take real-time priority, as the
        plant's do: a loop on the wall clock answers in time only so under load."""
        self._newest, self._backlog, self._switched_ns = True, self._states, now_ns

        def first(data: bytes) -> None:
            if self._backlog is not None:
                self.destroy_subscription(self._backlog)
                self._backlog = None
            self._on_state(data)

        self._states = self._subscribe_states(contract.QOS_LATEST, first)
        self.get_logger().info("states on the wall clock (a real-time plant): the newest only "
                               "from here")
        self.priority = process_priority()
        if self.priority is False:
            self.get_logger().warning(REFUSED.format(what="the answers"))

    def _on_state(self, data: bytes) -> None:
        try:  # validated before anything is done with it
            ns, x, v = contract.piston_measurement(data, self.joints)
        except contract.MessageError as exc:
            self.counts["rejected"] += 1
            self.warn_once("state", f"joint state refused: {exc}")
            return
        now = time.time_ns()
        if not self._newest and on_wall_clock(ns, now):
            self._newest_only(now)
        elif now - self._switched_ns < SWITCH_NS and self._acted is not None and ns <= self._acted:
            return  # while both subscriptions deliver: one already acted on, or older
        if stale(ns, now):
            self.counts["stale"] += 1
            return
        if math.isnan(x):  # the plant's sensors dropped the piston: nothing to act on, and
            self.counts["dropouts"] += 1  # its stamp moves nothing (a stray one cannot either)
            return
        last = self.timeline.last
        verdict = self.timeline.judge(ns)
        if verdict == "repeat":  # a tick sent again: the same answer again
            if self._last_msg is not None:
                self.counts["repeated"] += 1
                self._pub.publish(self._last_msg)
            return
        if verdict == "held":
            self.counts["held"] += 1
            self.warn_once("held", f"joint state stamped {ns * 1e-9:.3f} s, off the plant's "
                           f"timeline at {last * 1e-9:.3f} s: held until a second one confirms "
                           "it (a stray message is dropped)")
            return
        if verdict == "new" and last is not None:
            self.get_logger().info(f"state time jumped from {last * 1e-9:.3f} to "
                                   f"{ns * 1e-9:.3f} s and went on: a new run")
            self.controller.reset()
            self._acted = None
        if verdict == "new" or self._acted is None:
            self.shaper.reset(x)
        # the step since the state last acted on (over a dropped frame: both ticks; over a
        # stall: one period, bumpless)
        dt = self.period if verdict == "new" or self._acted is None else \
            self.controller.step_over((ns - self._acted) * 1e-9, self.period)
        self._acted = ns
        t = ns * 1e-9
        if self.setpoint_profile.kind != "off":
            setpoint = self.setpoint_profile(t)
            self.shaper.reset(setpoint)  # a command from the topic later starts from here
        else:
            if self.command is None:
                self.command = x  # no command yet: hold where the piston is
            setpoint = self.shaper.update(self.command, dt)
        u = self.controller.update(setpoint, x, v, dt)
        self._last_msg = contract.voltage_message(u, ns, self.joints)
        self.counts["states"] += 1
        self._pub.publish(self._last_msg)

    def status(self) -> Status:
        silent = self.silence.silent()
        level = WARN if self.counts["rejected"] or silent else OK
        values = {"mode": self.controller.config.mode, "kv": f"{self.controller.kv:.3f}",
                  "setpoint": self.setpoint_profile.kind if self.setpoint_profile.kind != "off"
                  else f"topic {self.command}",
                  "unknown_parameters": ",".join(self.unknown_parameters) or "none",
                  "silent_inputs": "; ".join(silent) or "none",
                  "realtime_priority": str(self.priority).lower(),
                  **{f"{k}_count": v for k, v in self.counts.items()}}
        return level, "silent input: " + "; ".join(silent) if silent else "running", values


def main(args=None) -> int:
    return run_node(lambda: ControllerNode(actuator_rules(params_files(
        sys.argv if args is None else args))), args)


if __name__ == "__main__":
    sys.exit(main())
