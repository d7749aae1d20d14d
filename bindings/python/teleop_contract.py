"""The driver contract v3 of the assistive teleoperation loop (docs/DRIVER.md) for Python.

Generated from the Rust layout by shm_types::layout — do not edit; regenerate with: UPDATE_BINDINGS=1 cargo test --release -p shm-types --test bindings

ctypes structures with the Rust messages' C layout (each with the iceoryx2 type name the
iceoryx2 Python package reads from `type_name()`), the contract's constants, the service
names and the arm identity. Needs only the standard library.
"""

import ctypes
import json
import math
import struct

# contract: version, array sizes, channel settings and the watchdog
CONTRACT_VERSION = 3
JOINTS = 6
MAX_TASK_STATES = 16
MAX_GESTEMES = 32
MAX_PUBLISHERS = 1
MAX_SUBSCRIBERS = 4
SUBSCRIBER_BUFFER = 16
HISTORY_SIZE = 0
MAX_NOTIFIERS = 4
MAX_LISTENERS = 4
WATCHDOG_TICKS = 2
INTENT_SEQUENCE_NONE = 18446744073709551615


class JointStatus:
    """Bits of PlantStateMsg.joint_status (per module)."""

    HALTED = 1
    MOTION = 2
    BEYOND_LIMIT = 4
    ERROR = 8


class StateFlags:
    """Bits of PlantStateMsg.flags."""

    END_OF_RUN = 1
    EMERGENCY_STOP = 2
    WATCHDOG_HALT = 4


class TruthPhase:
    """Values of GroundTruthMsg.phase."""

    FOLLOWING = 0
    DEVIATING = 1
    RETURNING = 2
    DONE = 3


class CommandMode:
    """Values of CommandMsg.mode."""

    VELOCITY = 0
    HALT = 1


class PlantStateMsg(ctypes.Structure):
    """On teleop/<run>/state: 408 bytes, aligned to 8."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),  # offset 0
        ("publish_ns", ctypes.c_uint64),  # offset 8
        ("time", ctypes.c_double),  # offset 16
        ("period", ctypes.c_double),  # offset 24
        ("joint_positions", ctypes.c_double * 6),  # offset 32
        ("joint_velocities", ctypes.c_double * 6),  # offset 80
        ("applied_commands", ctypes.c_double * 6),  # offset 128
        ("wrench_sensor", ctypes.c_double * 6),  # offset 176
        ("wrench_tool_base", ctypes.c_double * 6),  # offset 224
        ("tool_position", ctypes.c_double * 3),  # offset 272
        ("tool_orientation", ctypes.c_double * 4),  # offset 296
        ("sensor_age", ctypes.c_double),  # offset 328
        ("joint_status", ctypes.c_uint32 * 6),  # offset 336
        ("sensor_status", ctypes.c_uint32),  # offset 360
        ("flags", ctypes.c_uint32),  # offset 364
        ("raw_counts", ctypes.c_int16 * 6),  # offset 368
        ("filter_id", ctypes.c_uint8),  # offset 380
        ("_pad", ctypes.c_uint8 * 3),  # offset 381
        ("rejected_commands", ctypes.c_uint64),  # offset 384
        ("session", ctypes.c_uint64),  # offset 392
        ("arm_id", ctypes.c_uint64),  # offset 400
    ]

    @staticmethod
    def type_name() -> str:
        return "teleop::PlantState::v3"


class CommandMsg(ctypes.Structure):
    """On teleop/<run>/command: 120 bytes, aligned to 8."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),  # offset 0
        ("time", ctypes.c_double),  # offset 8
        ("receive_ns", ctypes.c_uint64),  # offset 16
        ("send_ns", ctypes.c_uint64),  # offset 24
        ("joint_velocities", ctypes.c_double * 6),  # offset 32
        ("mode", ctypes.c_uint32),  # offset 80
        ("reasons", ctypes.c_uint32),  # offset 84
        ("intent_sequence", ctypes.c_uint64),  # offset 88
        ("fixture_weight", ctypes.c_double),  # offset 96
        ("refused_intents", ctypes.c_uint64),  # offset 104
        ("budget_overruns", ctypes.c_uint64),  # offset 112
    ]

    @staticmethod
    def type_name() -> str:
        return "teleop::Command::v3"


class IntentMsg(ctypes.Structure):
    """On teleop/<run>/intent: 528 bytes, aligned to 8."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),  # offset 0
        ("time", ctypes.c_double),  # offset 8
        ("send_ns", ctypes.c_uint64),  # offset 16
        ("compute_ns", ctypes.c_uint64),  # offset 24
        ("state_probs", ctypes.c_double * 16),  # offset 32
        ("gesteme_probs", ctypes.c_double * 32),  # offset 160
        ("confidence", ctypes.c_double),  # offset 416
        ("symbols", ctypes.c_uint64),  # offset 424
        ("superseded_states", ctypes.c_uint64),  # offset 432
        ("state_count", ctypes.c_uint32),  # offset 440
        ("gesteme_count", ctypes.c_uint32),  # offset 444
        ("most_probable", ctypes.c_uint32),  # offset 448
        ("gesteme", ctypes.c_uint32),  # offset 452
        ("cusum_alarm", ctypes.c_uint32),  # offset 456
        ("deadline_met", ctypes.c_uint32),  # offset 460
        ("log_likelihood", ctypes.c_double),  # offset 464
        ("cusum_statistic", ctypes.c_double),  # offset 472
        ("evidence_sequence", ctypes.c_uint64),  # offset 480
        ("evidence_age", ctypes.c_double),  # offset 488
        ("budget_overruns", ctypes.c_uint64),  # offset 496
        ("lost_states", ctypes.c_uint64),  # offset 504
        ("deferred_symbols", ctypes.c_uint64),  # offset 512
        ("previous_work_ns", ctypes.c_uint64),  # offset 520
    ]

    @staticmethod
    def type_name() -> str:
        return "teleop::Intent::v3"


class GroundTruthMsg(ctypes.Structure):
    """On teleop/<run>/truth: 192 bytes, aligned to 8. OPTIONAL: published by plant-sim only; a real driver need not publish it and nothing in the loop reads it (tools score the loop with it)."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),  # offset 0
        ("session", ctypes.c_uint64),  # offset 8
        ("time", ctypes.c_double),  # offset 16
        ("hand_force", ctypes.c_double * 3),  # offset 24
        ("intent_point", ctypes.c_double * 3),  # offset 48
        ("true_wrench", ctypes.c_double * 6),  # offset 72
        ("contact_force", ctypes.c_double * 3),  # offset 120
        ("clearance", ctypes.c_double),  # offset 144
        ("contact_ticks", ctypes.c_uint64),  # offset 152
        ("contact_events", ctypes.c_uint64),  # offset 160
        ("sub_task", ctypes.c_int32),  # offset 168
        ("gesteme", ctypes.c_int32),  # offset 172
        ("script_entry", ctypes.c_int32),  # offset 176
        ("phase", ctypes.c_uint32),  # offset 180
        ("contacts", ctypes.c_uint32),  # offset 184
        ("_pad", ctypes.c_uint8 * 4),  # offset 188
    ]

    @staticmethod
    def type_name() -> str:
        return "teleop::GroundTruth::v3"


# Every message: (class, size, alignment, [(field, offset, size), ...]) as Rust lays it out.
LAYOUT = {
    "PlantStateMsg": (PlantStateMsg, 408, 8, [("sequence", 0, 8), ("publish_ns", 8, 8), ("time", 16, 8), ("period", 24, 8), ("joint_positions", 32, 48), ("joint_velocities", 80, 48), ("applied_commands", 128, 48), ("wrench_sensor", 176, 48), ("wrench_tool_base", 224, 48), ("tool_position", 272, 24), ("tool_orientation", 296, 32), ("sensor_age", 328, 8), ("joint_status", 336, 24), ("sensor_status", 360, 4), ("flags", 364, 4), ("raw_counts", 368, 12), ("filter_id", 380, 1), ("_pad", 381, 3), ("rejected_commands", 384, 8), ("session", 392, 8), ("arm_id", 400, 8)]),
    "CommandMsg": (CommandMsg, 120, 8, [("sequence", 0, 8), ("time", 8, 8), ("receive_ns", 16, 8), ("send_ns", 24, 8), ("joint_velocities", 32, 48), ("mode", 80, 4), ("reasons", 84, 4), ("intent_sequence", 88, 8), ("fixture_weight", 96, 8), ("refused_intents", 104, 8), ("budget_overruns", 112, 8)]),
    "IntentMsg": (IntentMsg, 528, 8, [("sequence", 0, 8), ("time", 8, 8), ("send_ns", 16, 8), ("compute_ns", 24, 8), ("state_probs", 32, 128), ("gesteme_probs", 160, 256), ("confidence", 416, 8), ("symbols", 424, 8), ("superseded_states", 432, 8), ("state_count", 440, 4), ("gesteme_count", 444, 4), ("most_probable", 448, 4), ("gesteme", 452, 4), ("cusum_alarm", 456, 4), ("deadline_met", 460, 4), ("log_likelihood", 464, 8), ("cusum_statistic", 472, 8), ("evidence_sequence", 480, 8), ("evidence_age", 488, 8), ("budget_overruns", 496, 8), ("lost_states", 504, 8), ("deferred_symbols", 512, 8), ("previous_work_ns", 520, 8)]),
    "GroundTruthMsg": (GroundTruthMsg, 192, 8, [("sequence", 0, 8), ("session", 8, 8), ("time", 16, 8), ("hand_force", 24, 24), ("intent_point", 48, 24), ("true_wrench", 72, 48), ("contact_force", 120, 24), ("clearance", 144, 8), ("contact_ticks", 152, 8), ("contact_events", 160, 8), ("sub_task", 168, 4), ("gesteme", 172, 4), ("script_entry", 176, 4), ("phase", 180, 4), ("contacts", 184, 4), ("_pad", 188, 4)]),
}


def service_names(run: str) -> dict:
    """The run's services: {"state": "teleop/<run>/state", "state/wake": ..., ...}; "truth"
    is optional (published by plant-sim only)."""
    ok = 1 <= len(run) <= 64 and all(c.isascii() and (c.isalnum() or c in "_-") for c in run)
    if not ok:
        raise ValueError(f"run prefix {run!r} must be 1-64 characters of A-Z a-z 0-9 _ -")
    names = {}
    for channel in ("state", "command", "intent", "truth"):
        names[channel] = f"teleop/{run}/{channel}"
        names[channel + "/wake"] = f"teleop/{run}/{channel}/wake"
    return names


JOINT_FIELDS = (
    "a", "alpha", "d", "theta_offset", "min_position", "max_position",
    "max_velocity", "max_acceleration", "max_torque", "link_mass",
)


def arm_id(description: dict) -> int:
    """The arm's identity (PlantStateMsg.arm_id) from a parsed arm description file: FNV-1a
    64 over every number rounded to whole nano-units as a little-endian int64, in the order
    joints x JOINT_FIELDS, sensor_offset, tool_offset, tool_mass, home; never 0."""
    values = [j[f] for j in description["joints"] for f in JOINT_FIELDS]
    values += [description["sensor_offset"], description["tool_offset"], description["tool_mass"]]
    values += list(description["home"])
    h = 0xCBF29CE484222325
    for v in values:
        v = float(v)
        if not math.isfinite(v) or abs(v) > 1e6:
            raise ValueError(f"arm description value {v} must be finite and within ±1e6")
        for b in struct.pack("<q", round(v * 1e9)):
            h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return max(h, 1)


def load_arm(path: str) -> dict:
    """Reads an arm description file (JSON); checks only what arm_id needs."""
    with open(path, encoding="utf-8") as f:
        description = json.load(f)
    if len(description.get("joints", [])) != JOINTS:
        raise ValueError(f"arm file {path}: joints: {len(description.get('joints', []))} given, the contract carries exactly {JOINTS}")
    return description
