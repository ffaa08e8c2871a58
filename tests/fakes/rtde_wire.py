"""RTDE wire format of a UR controller (protocol version 2), for the fake controller.

A package is ``uint16 size`` (header included, big-endian) + ``uint8 type`` + payload. The
types are the ASCII letters of the UR RTDE guide: V (request protocol version), v (get URControl
version), M (text message), U (data package), O (setup outputs), I (setup inputs), S (start),
P (pause). Field types follow the RTDE guide's tables; ur_rtde decodes with its own table, so
every name here must carry the type the real controller gives it.
"""

import struct

HEADER = struct.Struct(">HB")

#: struct format of each RTDE type (big-endian, as on the wire).
TYPE_FORMATS: dict[str, str] = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}

_V6 = "VECTOR6D"
#: Controller output fields (RTDE guide, PolyScope 5.x) and their types.
OUTPUT_TYPES: dict[str, str] = {
    "timestamp": "DOUBLE",
    "target_q": _V6,
    "target_qd": _V6,
    "target_qdd": _V6,
    "target_current": _V6,
    "target_moment": _V6,
    "actual_q": _V6,
    "actual_qd": _V6,
    "actual_current": _V6,
    "actual_current_window": _V6,
    "joint_control_output": _V6,
    "actual_TCP_pose": _V6,
    "actual_TCP_speed": _V6,
    "actual_TCP_force": _V6,
    "target_TCP_pose": _V6,
    "target_TCP_speed": _V6,
    "actual_digital_input_bits": "UINT64",
    "joint_temperatures": _V6,
    "actual_execution_time": "DOUBLE",
    "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32",
    "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D",
    "speed_scaling": "DOUBLE",
    "target_speed_fraction": "DOUBLE",
    "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE",
    "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE",
    "actual_joint_voltage": _V6,
    "actual_digital_output_bits": "UINT64",
    "runtime_state": "UINT32",
    "elbow_position": "VECTOR3D",
    "elbow_velocity": "VECTOR3D",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "analog_io_types": "UINT32",
    "standard_analog_input0": "DOUBLE",
    "standard_analog_input1": "DOUBLE",
    "standard_analog_output0": "DOUBLE",
    "standard_analog_output1": "DOUBLE",
    "io_current": "DOUBLE",
    "tool_mode": "UINT32",
    "tool_analog_input_types": "UINT32",
    "tool_analog_input0": "DOUBLE",
    "tool_analog_input1": "DOUBLE",
    "tool_output_voltage": "INT32",
    "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE",
    "tcp_force_scalar": "DOUBLE",
    "output_bit_registers0_to_31": "UINT32",
    "output_bit_registers32_to_63": "UINT32",
    "ft_raw_wrench": _V6,
    "payload": "DOUBLE",
    "payload_cog": "VECTOR3D",
    "payload_inertia": _V6,
    "script_control_line": "UINT32",
}
for _i in range(48):
    OUTPUT_TYPES[f"output_int_register_{_i}"] = "INT32"
    OUTPUT_TYPES[f"output_double_register_{_i}"] = "DOUBLE"
for _i in range(64, 128):
    OUTPUT_TYPES[f"output_bit_register_{_i}"] = "BOOL"

#: Controller input fields a client may write.
INPUT_TYPES: dict[str, str] = {
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8",
    "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": _V6,
}
for _i in range(48):
    INPUT_TYPES[f"input_int_register_{_i}"] = "INT32"
    INPUT_TYPES[f"input_double_register_{_i}"] = "DOUBLE"
for _i in range(64, 128):
    INPUT_TYPES[f"input_bit_register_{_i}"] = "BOOL"


def package(kind: str, payload: bytes = b"") -> bytes:
    """One RTDE package of type letter ``kind``."""
    return HEADER.pack(HEADER.size + len(payload), ord(kind)) + payload


def recipe_struct(types: list[str]) -> struct.Struct:
    """The struct that packs one data package body (after the recipe id) of these types."""
    return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in types))


def zero(rtde_type: str):
    """The zero value of an RTDE type (a list for vector types)."""
    fmt = TYPE_FORMATS[rtde_type]
    n = int(fmt[0]) if fmt[0].isdigit() else 1
    base = False if fmt[-1] == "?" else 0
    return [base] * n if n > 1 else base


def flatten(values: list) -> list:
    """Flattens vector values so they feed a :func:`recipe_struct`."""
    out: list = []
    for v in values:
        if isinstance(v, (list, tuple)):
            out.extend(v)
        else:
            out.append(v)
    return out


def unflatten(types: list[str], flat: tuple) -> list:
    """Inverse of :func:`flatten` for these types."""
    out, i = [], 0
    for t in types:
        n = int(TYPE_FORMATS[t][0]) if TYPE_FORMATS[t][0].isdigit() else 1
        out.append(list(flat[i : i + n]) if n > 1 else flat[i])
        i += n
    return out


def text_message(message: str, source: str = "fake_ur", level: int = 1) -> bytes:
    """An M package in protocol version 2 layout (length-prefixed message and source, level)."""
    m, s = message.encode()[:255], source.encode()[:255]
    return package("M", bytes([len(m)]) + m + bytes([len(s)]) + s + bytes([level]))
