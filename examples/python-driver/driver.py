#!/usr/bin/env python3
"""A robot driver in Python on the driver contract (docs/DRIVER.md), with the iceoryx2 Python
package (PyPI `iceoryx2` 0.10.0) and the generated binding `bindings/python/teleop_contract.py`.

A constant-pose PowerCube standing in for a robot, like the Rust `example-driver`: it publishes
its state every tick on teleop/<run>/state at absolute deadlines t0 + n*T, applies the
controller's newest command (reporting it; the pose stays), halts when commands stop
(the watchdog, WATCHDOG_TICKS ticks), refuses malformed commands, ignores foreign, late and
duplicate ones, and ends with a last END_OF_RUN state — also on SIGINT / SIGTERM.

    python3 examples/python-driver/driver.py --prefix myrun --rate 500 --duration 10

The robot's I/O is three methods of `Robot` (read, command, halt): replace them for real
hardware. The tool pose is that of the arm file's home pose, computed once by the caller
(`--tool-position`, default: the PowerCube's home tool point).
"""

import argparse
import ctypes
import os
import signal
import stat
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "bindings", "python"))

import iceoryx2 as iox2  # noqa: E402
import teleop_contract as tc  # noqa: E402

CLOCK = time.CLOCK_MONOTONIC


def now_ns() -> int:
    """CLOCK_MONOTONIC, ns: the one clock of every process of the loop."""
    return time.clock_gettime_ns(CLOCK)


def sleep_until_ns(deadline: int) -> None:
    """Sleeps to an absolute CLOCK_MONOTONIC deadline: the remaining time is recomputed
    from the clock after every wake-up, so a late wake-up never shifts later deadlines."""
    while True:
        left = deadline - now_ns()
        if left <= 0:
            return
        time.sleep(left * 1e-9)


def loop_domain():
    """The loop's own iceoryx2 domain (docs/DRIVER.md, "The iceoryx2 domain"): the same
    root path and shared-memory prefix as `shm_types::services::local_domain()`, so that
    this driver meets the controller; the root folder made 0700 and refused if not ours."""
    uid = os.geteuid()
    root = os.environ.get("TELEOP_ICEORYX2_ROOT")
    if not root:
        xdg = os.environ.get("XDG_RUNTIME_DIR")
        if xdg and os.path.isdir(xdg) and os.stat(xdg).st_uid == uid:
            root = os.path.join(xdg, "teleop-iceoryx2")
        else:
            root = f"/tmp/teleop-iceoryx2-{uid}"
    root = root.rstrip("/")
    if not os.path.lexists(root):
        os.mkdir(root, 0o700)
    st = os.lstat(root)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid:
        raise SystemExit(f"python-driver: {root}: not a folder of user {uid}; refusing it")
    os.chmod(root, 0o700)
    prefix = f"teleop_u{uid}_"
    config = iox2.config.default()
    config.global_cfg.root_path = iox2.Path.new(root + "/")
    config.global_cfg.prefix = iox2.FileName.new(prefix)
    return config, prefix


def secure_shared_memory(prefix: str):
    """iceoryx2 creates its global segment 0666: in this user's own domain nobody else
    needs it. Refuses an object of the prefix that another user owns."""
    uid = os.geteuid()
    for name in os.listdir("/dev/shm"):
        if name.startswith(prefix):
            path = os.path.join("/dev/shm", name)
            st = os.lstat(path)
            if st.st_uid != uid:
                raise SystemExit(f"python-driver: {path} belongs to user {st.st_uid}; refusing it")
            os.chmod(path, 0o600)


class Ports:
    """The driver's ends of the run's services, with the contract's exact settings."""

    def __init__(self, run: str):
        iox2.set_log_level(iox2.LogLevel.Error)
        names = tc.service_names(run)
        config, prefix = loop_domain()
        secure_shared_memory(prefix)
        self.node = (
            iox2.NodeBuilder.new()
            .config(config)
            .name(iox2.NodeName.new("python-driver"))
            # The process handles SIGINT / SIGTERM itself.
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        # The node made the domain's global segment (0666): make it private.
        secure_shared_memory(prefix)
        # What dead nodes left behind (a crashed predecessor's publisher) goes first.
        self.node.try_cleanup_dead_nodes()

        def pubsub(name, payload):
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .publish_subscribe(payload)
                .max_publishers(tc.MAX_PUBLISHERS)
                .max_subscribers(tc.MAX_SUBSCRIBERS)
                .history_size(tc.HISTORY_SIZE)
                .subscriber_max_buffer_size(tc.SUBSCRIBER_BUFFER)
                .enable_safe_overflow(True)
                .open_or_create()
            )

        def event(name):
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .event()
                .max_notifiers(tc.MAX_NOTIFIERS)
                .max_listeners(tc.MAX_LISTENERS)
                .open_or_create()
            )

        self.state_service = pubsub(names["state"], tc.PlantStateMsg)
        self.state = self.state_service.publisher_builder().create()
        self.state_wake = event(names["state/wake"]).notifier_builder().create()
        self.command_service = pubsub(names["command"], tc.CommandMsg)
        self.command = self.command_service.subscriber_builder().create()
        self.command_wake = event(names["command/wake"]).listener_builder().create()
        self.intent_service = pubsub(names["intent"], tc.IntentMsg)
        self.intent = self.intent_service.subscriber_builder().create()

    def publish(self, msg: "tc.PlantStateMsg") -> None:
        sample = self.state.loan_uninit()
        sample = sample.write_payload(msg)
        sample.send()
        self.state_wake.notify()

    def commands(self):
        """Every command waiting, copied out."""
        while True:
            sample = self.command.receive()
            if sample is None:
                return
            c = tc.CommandMsg()
            ctypes.memmove(ctypes.addressof(c), sample.payload_ptr, ctypes.sizeof(c))
            yield c

    def drain_intents(self) -> None:
        while self.intent.receive() is not None:
            pass

    def wait_for_command(self, timeout_ns: int) -> None:
        if timeout_ns > 0:
            # iceoryx2 takes a zero timeout as "for ever": at least 1 µs.
            try:
                self.command_wake.timed_wait(iox2.Duration.from_micros(max(1, timeout_ns // 1000)))
            except iox2.ListenerWaitError:
                # A signal (SIGINT / SIGTERM) interrupts the wait with InterruptSignal: the
                # tick loop sees the stop request and ends the run with END_OF_RUN. Anything
                # else ends this wait early too; the deadline comes from the clock anyway.
                pass


class Robot:
    """The hardware: replace these three methods."""

    def __init__(self, arm: dict, tool_position, wrench):
        self.arm = arm
        self.q = list(arm["home"])
        self.tool_position = tool_position
        self.wrench = wrench

    def read(self, s: "tc.PlantStateMsg") -> None:
        """Fill in the measured state (joint positions, wrench, tool pose, sensor age)."""
        for i in range(tc.JOINTS):
            s.joint_positions[i] = self.q[i]
            s.joint_velocities[i] = 0.0
            s.wrench_tool_base[i] = self.wrench[i]
            s.wrench_sensor[i] = self.wrench[i]
        for i in range(3):
            s.tool_position[i] = self.tool_position[i]
        # Pointing straight down, tool x along base -x: a rotation of pi about base y.
        s.tool_orientation[:] = (0.0, 1.0, 0.0, 0.0)
        s.sensor_age = 0.0

    def command(self, velocities) -> None:
        """Run the joints at these velocities (already clamped to the limits)."""

    def halt(self) -> None:
        """Stop every joint now."""


class Driver:
    """The contract's rules, tick by tick (docs/DRIVER.md §4–§7)."""

    def __init__(self, robot: Robot, period_ns: int, arm_id: int):
        self.robot = robot
        self.period_ns = period_ns
        self.msg = tc.PlantStateMsg()
        self.msg.period = period_ns * 1e-9
        self.msg.session = now_ns()  # a new session: sequence numbers start at 0
        self.msg.arm_id = arm_id
        self.newest = None  # the newest command by sequence
        self.newest_refused = False
        self.watchdog = False
        self.limits = [j["max_velocity"] for j in robot.arm["joints"]]
        self.counts = {"foreign": 0, "duplicate": 0, "late": 0, "refused": 0,
                       "watchdog_ticks": 0, "deadline_misses": 0}

    def take(self, c: "tc.CommandMsg", n: int) -> None:
        """Keeps the newest command by sequence; a foreign, duplicate or late one is ignored
        (counted, never applied); a malformed one is refused (counted in rejected_commands)."""
        if c.sequence > n:
            self.counts["foreign"] += 1
            return
        if self.newest is not None and c.sequence <= self.newest.sequence:
            self.counts["duplicate" if c.sequence == self.newest.sequence else "late"] += 1
            return
        valid_velocity = c.mode == tc.CommandMode.VELOCITY and all(
            v == v and abs(v) != float("inf") for v in c.joint_velocities)
        self.newest_refused = c.mode != tc.CommandMode.HALT and not valid_velocity
        if self.newest_refused:
            self.msg.rejected_commands += 1
        self.newest = c

    def step(self, n: int) -> None:
        """Applies the newest command to the step from state n (or halts)."""
        s = self.msg
        self.watchdog = False
        for i in range(tc.JOINTS):
            s.applied_commands[i] = 0.0
        c = self.newest
        if c is not None and c.sequence + tc.WATCHDOG_TICKS > n:
            if self.newest_refused:
                self.robot.halt()
                status = tc.JointStatus.HALTED | tc.JointStatus.ERROR
            elif c.mode == tc.CommandMode.HALT:
                self.robot.halt()
                status = tc.JointStatus.HALTED
            else:
                v = [max(-lim, min(lim, x)) for x, lim in zip(c.joint_velocities, self.limits)]
                self.robot.command(v)
                s.applied_commands[:] = v
                status = 0
        else:
            self.robot.halt()
            status = tc.JointStatus.HALTED
            # Before the first command the arm simply waits, halted.
            self.watchdog = c is not None
            if self.watchdog:
                self.counts["watchdog_ticks"] += 1
        s.joint_status[:] = [status] * tc.JOINTS


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--prefix", "--run", dest="prefix", required=True,
                   help="run prefix (teleop/<prefix>/...); --run is the old name")
    p.add_argument("--rate", type=float, default=500.0, help="tick rate, Hz (1 ... 8000)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds, then END_OF_RUN")
    p.add_argument("--arm", default=os.path.join(HERE, "..", "..", "assets", "arms", "powercube.json"),
                   help="the arm description file (the controller's --arm must be the same)")
    p.add_argument("--wrench", default="5,0,0,0,0,0", help="FX,FY,FZ,TX,TY,TZ at the tool, base frame")
    p.add_argument("--tool-position", default="-0.45,0,0.25", help="X,Y,Z of the tool point, m")
    p.add_argument("--peer-timeout", type=float, default=20.0)
    p.add_argument("--no-recognizer", action="store_true", help="do not wait for the recogniser")
    a = p.parse_args()
    if not (1.0 <= a.rate <= 8000.0) or not a.duration > 0:
        print(f"python-driver: error: --rate {a.rate} must be within 1 ... 8000 Hz and --duration positive", file=sys.stderr)
        return 1
    try:
        arm = tc.load_arm(a.arm)
        arm_id = tc.arm_id(arm)
        wrench = [float(x) for x in a.wrench.split(",")]
        tool = [float(x) for x in a.tool_position.split(",")]
        if len(wrench) != 6 or len(tool) != 3:
            raise ValueError("--wrench needs 6 numbers, --tool-position 3")
    except (OSError, ValueError, KeyError) as e:
        print(f"python-driver: error: {e}", file=sys.stderr)
        return 1

    stop = {"signal": None}

    def on_signal(signum, _frame):
        if stop["signal"] is not None:
            os._exit(1)  # a second signal ends the process at once
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    ports = Ports(a.prefix)
    waited = now_ns()
    while not (ports.state_service.dynamic_config.number_of_subscribers >= (1 if a.no_recognizer else 2)
               and ports.command_service.dynamic_config.number_of_publishers >= 1
               and (a.no_recognizer or ports.intent_service.dynamic_config.number_of_publishers >= 1)):
        if stop["signal"] is not None:
            return 0
        if now_ns() - waited > a.peer_timeout * 1e9:
            print(f"python-driver: error: the peers did not connect to teleop/{a.prefix}/ within {a.peer_timeout} s", file=sys.stderr)
            return 1
        time.sleep(0.002)

    period_ns = round(1e9 / a.rate)
    ticks = round(a.duration * a.rate)
    driver = Driver(Robot(arm, tool, wrench), period_ns, arm_id)
    s = driver.msg
    print(f"python-driver: session {s.session}, arm {arm_id:#018x}, {a.rate} Hz", file=sys.stderr)
    t0 = now_ns() + 5_000_000
    n = 0
    while True:
        sleep_until_ns(t0 + n * period_ns)  # absolute deadlines: no drift
        last = n == ticks or stop["signal"] is not None
        if stop["signal"] is not None:
            driver.robot.halt()  # the last state reports the motors standing
            s.applied_commands[:] = [0.0] * tc.JOINTS
            s.joint_status[:] = [tc.JointStatus.HALTED] * tc.JOINTS
        driver.robot.read(s)
        s.sequence = n
        s.time = n * s.period
        s.flags = (tc.StateFlags.END_OF_RUN if last else 0) | (tc.StateFlags.WATCHDOG_HALT if driver.watchdog else 0)
        s.publish_ns = now_ns()
        ports.publish(s)
        if last:
            break
        deadline = t0 + (n + 1) * period_ns
        while True:
            for c in ports.commands():
                driver.take(c, n)
            ports.drain_intents()
            left = deadline - now_ns()
            if (driver.newest is not None and driver.newest.sequence == n) or left <= 0:
                break
            ports.wait_for_command(left)
        if driver.newest is None or driver.newest.sequence != n:
            driver.counts["deadline_misses"] += 1
        driver.step(n)
        n += 1
    driver.robot.halt()
    # Late answers to the last state, then the ports go with the node.
    time.sleep(0.02)
    for c in ports.commands():
        pass
    counts = ", ".join(f"{v} {k}" for k, v in driver.counts.items())
    print(f"python-driver: {n + 1} states; {s.rejected_commands} refused; {counts}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
