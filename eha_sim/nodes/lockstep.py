"""The plant's side of the lockstep handshake, as a state machine without ROS.

Tick k may be stepped once, for every actuator the node hosts, (1) its voltage command stamped
t_k has come, (2) with wait_for_load, its load node's announcement reaches t_k (a force
stamped t_j means "F from tick j on"), and (3) every recorder holds tick k + 1 - WINDOW
(eha_msgs_py/receipt.py). Tick 0 is sent once the nodes started before the plant are
discovered (discovery_time), every recorder in the graph has said it is matched (HELLO_S
more at most) and every subscriber of a state topic in the graph is matched by the plant's
publisher (MATCH_S more at most: a tick 0 sent before that is not delivered to it). The
node feeds it what arrives and publishes what it allows; the times are monotonic seconds.
"""

from __future__ import annotations

from eha_msgs_py.receipt import RecorderTable

FORCE_HORIZON_NS = 1_000_000_000  # forces announced further ahead are refused
# A recorder in the graph says it is matched within this, or is left out (and misses the
# ticks before it matches). Its side of discovery can lag the plant's: on an idle 2-core
# machine 4 starts in 10 took 2.0-2.4 s for the recorder to see the plant's publisher, longer
# under load; a tick 0 sent before that does not reach it.
HELLO_S = 10.0
MATCH_S = 2.0  # a subscriber the graph shows is matched within this, or may miss tick 0


class Inputs:
    """One actuator's inputs: the current tick's voltage command, its load's announcement."""

    def __init__(self) -> None:
        self.got_voltage = False
        self.forces: list[tuple[int, float]] = []  # announced (tick ns, force), in order
        self.force_until = -1  # the announcement reaches this tick (ns)


class Lockstep:
    def __init__(self, dt_ns: int, wait_for_load: bool, recorders: RecorderTable,
                 discovery_time: float, actuators: int = 1) -> None:
        self.dt_ns, self.wait_for_load, self.recorders = dt_ns, wait_for_load, recorders
        self.discovery_time = discovery_time
        self.tick = 0
        self.inputs = [Inputs() for _ in range(actuators)]
        self.waiting_on: list[str] = []  # the recorders the current tick waits for
        self.holds = 0  # ticks held back by recorders (each once, however long)
        self.longest_hold = 0.0  # s
        self._held_since: float | None = None
        self.left_out = False  # recorders in the graph that never spoke were left out

    @property
    def tick_ns(self) -> int:
        return self.tick * self.dt_ns

    # --- what arrives ---------------------------------------------------------------

    def voltage(self, stamp_ns: int, actuator: int = 0) -> bool:
        """A voltage command stamped `stamp_ns`: True if it answers the current tick."""
        if stamp_ns != self.tick_ns:
            return False
        self.inputs[actuator].got_voltage = True
        return True

    def hold_voltage(self, actuator: int = 0) -> None:
        """The current tick's state went out without a value to act on (its sensors dropped
        the frame): no command will answer it, the last one is held (a drive's hold)."""
        self.inputs[actuator].got_voltage = True

    def force(self, stamp_ns: int, force: float, actuator: int = 0) -> str:
        """An announced force: 'taken', 'stale' (for a tick gone by) or 'ahead' (beyond
        FORCE_HORIZON_NS: a load node on another clock)."""
        if stamp_ns < self.tick_ns:
            return "stale"
        if stamp_ns > self.tick_ns + FORCE_HORIZON_NS:
            return "ahead"
        inp = self.inputs[actuator]
        inp.forces.append((stamp_ns, force))
        inp.force_until = max(inp.force_until, stamp_ns)
        return "taken"

    # --- the decisions --------------------------------------------------------------

    def missing(self) -> list[tuple[int, str]]:
        """The inputs the current tick waits for: (actuator, 'voltage' or 'load')."""
        return [(i, name) for i, inp in enumerate(self.inputs) for name, got, needed in (
            ("voltage", inp.got_voltage, True),
            ("load", inp.force_until >= self.tick_ns, self.wait_for_load)) if needed and not got]

    def may_step(self, now: float) -> bool:
        """Whether the current tick may be stepped now; counts the holds by recorders (on the
        per-tick path: no list built for the inputs, see missing() for their names)."""
        for inp in self.inputs:
            if not inp.got_voltage or (self.wait_for_load and inp.force_until < self.tick_ns):
                return False
        self.waiting_on = self.recorders.waiting_for(self.tick + 1, self.dt_ns)
        if self.waiting_on:
            if self._held_since is None:
                self.holds += 1
                self._held_since = now
            return False
        if self._held_since is not None:
            self.longest_hold = max(self.longest_hold, now - self._held_since)
            self._held_since = None
        return True

    def force_at_tick(self, force: float, actuator: int = 0) -> float:
        """The force in effect at the current tick (the last announced at or before it)."""
        forces = self.inputs[actuator].forces
        while forces and forces[0][0] <= self.tick_ns:
            force = forces.pop(0)[1]
        return force

    def stepped(self) -> None:
        self.tick += 1
        for inp in self.inputs:
            inp.got_voltage = False

    def may_start(self, waited: float, unheard: int, unmatched: int = 0) -> bool:
        """Whether tick 0 may go, `waited` s after the start, with `unheard` recorders in the
        graph that have not said they are matched and `unmatched` subscribers of the state
        topics the plant's publishers have not matched yet; past HELLO_S (recorders) or
        MATCH_S (subscribers) it goes without them (`left_out` is set for recorders)."""
        waited -= self.discovery_time
        if waited < 0 or unheard > 0 and waited < HELLO_S or unmatched > 0 and waited < MATCH_S:
            return False
        self.left_out = self.left_out or unheard > 0
        return True

    def fresh_waited(self) -> bool:
        """Whether a recorder the tick waits for holds nothing yet (it needs the tick sent
        again; the others are behind, not missing it)."""
        return bool(set(self.waiting_on) & set(self.recorders.fresh()))
