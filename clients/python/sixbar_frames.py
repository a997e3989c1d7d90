"""ctypes mirrors of the sixbar wire frames (crates/sixbar-msgs, docs/protocol.md).

Each frame class has the same fields, sizes, alignment and iceoryx2 type name as the Rust
`#[repr(C)]` struct, which is what iceoryx2 compares before it connects a Python port to a Rust
one. The sizes are checked at import time against the Rust constants below.
"""

import ctypes

PROTOCOL_VERSION = 2
NODE_COUNT = 12
BAR_COUNT = 6
STRING_COUNT = 24

Vec3 = ctypes.c_double * 3
Vec3f = ctypes.c_float * 3


class Header(ctypes.Structure):
    """The first 16 bytes of every frame."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("kind", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8),
        ("session", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "sixbar::Header"


class RejectionCounters(ctypes.Structure):
    """Rejected command frames by reason."""

    _fields_ = [
        ("unknown_version", ctypes.c_uint32),
        ("malformed", ctypes.c_uint32),
        ("non_finite", ctypes.c_uint32),
        ("out_of_stroke", ctypes.c_uint32),
        ("stale_sequence", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "sixbar::RejectionCounters"


class ActuatorCommandFrame(ctypes.Structure):
    """Six target lengths, firmware -> plant (64 bytes)."""

    _fields_ = [
        ("header", Header),
        ("tick", ctypes.c_uint64),
        ("time_us", ctypes.c_uint64),
        ("period_us", ctypes.c_uint32),
        ("mode", ctypes.c_uint8),
        ("controller_state", ctypes.c_uint8),
        ("controller_fault", ctypes.c_uint8),
        ("flags", ctypes.c_uint8),
        ("target_length_m", ctypes.c_float * BAR_COUNT),
    ]

    @staticmethod
    def type_name() -> str:
        return "sixbar::ActuatorCommandFrame"


class SensorFrame(ctypes.Structure):
    """What the sensors measured, plant -> firmware (144 bytes)."""

    _fields_ = [
        ("header", Header),
        ("answers_sequence", ctypes.c_uint64),
        ("time_us", ctypes.c_uint64),
        ("length_m", ctypes.c_float * BAR_COUNT),
        ("force_n", ctypes.c_float * BAR_COUNT),
        ("orientation_wxyz", ctypes.c_float * 4),
        ("angular_rate_rad_s", Vec3f),
        ("specific_force_m_s2", Vec3f),
        ("status", ctypes.c_uint8 * BAR_COUNT),
        ("ground_contact", ctypes.c_uint16),
        ("flags", ctypes.c_uint32),
        ("rejected_commands", ctypes.c_uint32),
        ("publish_monotonic_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "sixbar::SensorFrame"


class TelemetryFrame(ctypes.Structure):
    """Ground truth of one control period, plant -> observers (1384 bytes)."""

    _fields_ = [
        ("header", Header),
        ("time_us", ctypes.c_uint64),
        ("answers_sequence", ctypes.c_uint64),
        ("commands_applied", ctypes.c_uint64),
        ("node_position_m", Vec3 * NODE_COUNT),
        ("node_velocity_m_s", Vec3 * NODE_COUNT),
        ("center_of_mass_m", Vec3),
        ("center_of_mass_velocity_m_s", Vec3),
        ("bar_length_m", ctypes.c_double * BAR_COUNT),
        ("actuator_force_n", ctypes.c_double * BAR_COUNT),
        ("string_tension_n", ctypes.c_double * STRING_COUNT),
        ("contact_normal_n", ctypes.c_double * NODE_COUNT),
        ("contact_friction_n", Vec3 * NODE_COUNT),
        ("kinetic_energy_j", ctypes.c_double),
        ("potential_energy_j", ctypes.c_double),
        ("rejections", RejectionCounters),
        ("ground_contact", ctypes.c_uint16),
        ("reserved", ctypes.c_uint16),
        ("flags", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "sixbar::TelemetryFrame"

    def nodes(self) -> list:
        """Node positions n1..n12 as lists [x, y, z] (metres)."""
        return [list(p) for p in self.node_position_m]


class OperatorFrame(ctypes.Structure):
    """One operator command (24 bytes)."""

    _fields_ = [("header", Header), ("command", ctypes.c_uint8), ("reserved", ctypes.c_uint8 * 7)]

    @staticmethod
    def type_name() -> str:
        return "sixbar::OperatorFrame"


class PlantInfoFrame(ctypes.Structure):
    """The plant's configuration, published once (history) on `sixbar/<instance>/plant_info` (72 bytes)."""

    _fields_ = [
        ("header", Header),
        ("period_us", ctypes.c_uint32),
        ("physics_step_ns", ctypes.c_uint32),
        ("retracted_length_m", ctypes.c_double),
        ("extended_length_m", ctypes.c_double),
        ("command_tolerance_m", ctypes.c_double),
        ("max_speed_m_per_s", ctypes.c_double),
        ("max_force_n", ctypes.c_double),
        ("flags", ctypes.c_uint32),
        ("model_digest", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "sixbar::PlantInfoFrame"


class OperatorAckFrame(ctypes.Structure):
    """The firmware's answer to one operator frame, on `sixbar/<instance>/operator_ack` (40 bytes)."""

    _fields_ = [
        ("header", Header),
        ("operator_session", ctypes.c_uint32),
        ("command", ctypes.c_uint8),
        ("outcome", ctypes.c_uint8),
        ("controller_state", ctypes.c_uint8),
        ("controller_fault", ctypes.c_uint8),
        ("operator_sequence", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
    ]

    # `outcome`
    APPLIED = 1
    REFUSED = 2
    INVALID_FRAME = 3

    @staticmethod
    def type_name() -> str:
        return "sixbar::OperatorAckFrame"


# the layouts asserted in crates/sixbar-msgs (size, alignment)
EXPECTED = {
    Header: (16, 8),
    RejectionCounters: (24, 4),
    ActuatorCommandFrame: (64, 8),
    SensorFrame: (144, 8),
    TelemetryFrame: (1384, 8),
    OperatorFrame: (24, 8),
    PlantInfoFrame: (72, 8),
    OperatorAckFrame: (40, 8),
}
for _cls, (_size, _align) in EXPECTED.items():
    assert ctypes.sizeof(_cls) == _size, f"{_cls.__name__}: {ctypes.sizeof(_cls)} bytes, Rust has {_size}"
    assert ctypes.alignment(_cls) == _align, f"{_cls.__name__}: alignment {ctypes.alignment(_cls)}, Rust has {_align}"
assert TelemetryFrame.rejections.offset == 1352 and TelemetryFrame.flags.offset == 1380
assert SensorFrame.status.offset == 120 and SensorFrame.rejected_commands.offset == 132
assert SensorFrame.publish_monotonic_ns.offset == 136
assert PlantInfoFrame.retracted_length_m.offset == 24 and PlantInfoFrame.flags.offset == 64
assert OperatorAckFrame.operator_session.offset == 16 and OperatorAckFrame.controller_fault.offset == 23
assert OperatorAckFrame.operator_sequence.offset == 24 and OperatorAckFrame.tick.offset == 32
