"""The Unitree Go2 low-level DDS messages of the paper's hardware set-up (Sec. IV-D; SPEC Sec. 5):
`unitree_go::msg::dds_::LowCmd_` / `LowState_`, the LowCmd CRC, the wireless remote and the
motion-switcher RPC that releases the built-in sport mode.

The registry's `unitree-sdk2` wheel does not import here (it needs `cyclonedds==0.10.2`, which
builds only against the Cyclone DDS C library, and its `__init__` imports a `b2` subpackage the
wheel lacks), so QuietPaw defines the same wire types itself with `cyclonedds` (11.x). What must
match is the DDS type name and the CDR layout: field order, primitive types and array lengths,
all `@final` structs. The layout (from the Unitree IDL, `unitree_go/msg/*.idl`):

    MotorCmd_   mode u8, q f32, dq f32, tau f32, kp f32, kd f32, reserve u32[3]
    BmsCmd_     off u8, reserve u8[3]
    LowCmd_     head u8[2], level_flag u8, frame_reserve u8, sn u32[2], version u32[2],
                bandwidth u16, motor_cmd MotorCmd_[20], bms_cmd BmsCmd_, wireless_remote u8[40],
                led u8[12], fan u8[2], gpio u8, reserve u32, crc u32
    MotorState_ mode u8, q f32, dq f32, ddq f32, tau_est f32, q_raw f32, dq_raw f32, ddq_raw f32,
                temperature u8, lost u32, reserve u32[2]
    IMUState_   quaternion f32[4] (w, x, y, z), gyroscope f32[3] (rad/s, body),
                accelerometer f32[3] (m/s^2), rpy f32[3] (rad), temperature u8
    BmsState_   version_high u8, version_low u8, status u8, soc u8, current i32, cycle u16,
                bq_ntc u8[2], mcu_ntc u8[2], cell_vol u16[15]
    LowState_   head u8[2], level_flag u8, frame_reserve u8, sn u32[2], version u32[2],
                bandwidth u16, imu_state IMUState_, motor_state MotorState_[20],
                bms_state BmsState_, foot_force i16[4], foot_force_est i16[4], tick u32,
                wireless_remote u8[40], bit_flag u8, adc_reel f32, temperature_ntc1 u8,
                temperature_ntc2 u8, power_v f32, power_a f32, fan_frequency u16[4],
                reserve u32, crc u32

**CRC.** The robot drops a LowCmd whose `crc` is wrong, and the bridge a LowState_ whose `crc` is (the same
algorithm over its 1180-byte C struct, `low_state_crc`). The SDK computes it with `crc32_core`
over the command's in-memory C struct (little-endian, natural alignment: 812 bytes) read as
32-bit words, all but the last (the crc itself, 202 words): CRC-32 with polynomial 0x04C11DB7,
initial value 0xFFFFFFFF, no reflection, no final xor, each word fed most significant bit
first. That equals CRC-32/MPEG-2 over the words written big-endian, which is what `crc32_core`
below computes, byte-wise with a table.

**Motors.** Of the `NUM_MOTOR_SLOTS` slots of `motor_cmd` / `motor_state`, the first
`robots.go2.NUM_JOINTS` drive the legs FR, FL, RR, RL, each hip (0), thigh (1), calf (2); the rest
are unused. `robots.go2.MOTOR_JOINTS` names them with the MuJoCo joint names so every mapping to a
policy's action order is made by name.

**Wireless remote** (`wireless_remote`, 40 bytes): head u8[2], a u16 of key bits (bit 0..15:
R1, L1, start, select, R2, L2, F1, F2, A, B, X, Y, up, right, down, left), then f32 lx, rx, ry,
L2, ly (sticks in [-1, 1], ly forward positive, lx right positive), 16 idle bytes.
"""

# No `from __future__ import annotations`: cyclonedds reads the field annotations as objects.
import json
import socket
import struct
from dataclasses import dataclass, field

import cyclonedds.idl as idl
import cyclonedds.idl.annotations as annotate
import cyclonedds.idl.types as t

LOWCMD_TOPIC = "rt/lowcmd"
LOWSTATE_TOPIC = "rt/lowstate"
# The SDK's RPC services answer on rt/api/<service>/response what arrives on rt/api/<service>/request.
API_CHECK_MODE, API_RELEASE_MODE = 1001, 1003  # service "motion_switcher"
API_STAND_DOWN = 1005  # service "sport"

NUM_MOTOR_SLOTS = 20  # motor_cmd / motor_state entries of LowCmd_ / LowState_, fixed by the IDL
NUM_LED_BYTES = 12  # LowCmd_ led u8[12], fixed by the IDL (not the joint count)
HEAD = (0xFE, 0xEF)
LEVEL_LOW = 0xFF  # level_flag of low-level (joint) control
MODE_SERVO = 0x01  # motor mode: closed-loop FOC servo
POS_STOP = 2.146e9  # q value meaning "no position target"
VEL_STOP = 16000.0  # dq value meaning "no velocity target"


def _zeros(n: int):
    return field(default_factory=lambda: [0] * n)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorCmd_(idl.IdlStruct, typename="unitree_go.msg.dds_.MotorCmd_"):
    mode: t.uint8 = 0
    q: t.float32 = 0.0
    dq: t.float32 = 0.0
    tau: t.float32 = 0.0
    kp: t.float32 = 0.0
    kd: t.float32 = 0.0
    reserve: t.array[t.uint32, 3] = _zeros(3)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class BmsCmd_(idl.IdlStruct, typename="unitree_go.msg.dds_.BmsCmd_"):
    off: t.uint8 = 0
    reserve: t.array[t.uint8, 3] = _zeros(3)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class LowCmd_(idl.IdlStruct, typename="unitree_go.msg.dds_.LowCmd_"):
    head: t.array[t.uint8, 2] = field(default_factory=lambda: list(HEAD))
    level_flag: t.uint8 = LEVEL_LOW
    frame_reserve: t.uint8 = 0
    sn: t.array[t.uint32, 2] = _zeros(2)
    version: t.array[t.uint32, 2] = _zeros(2)
    bandwidth: t.uint16 = 0
    motor_cmd: t.array[MotorCmd_, NUM_MOTOR_SLOTS] = field(
        default_factory=lambda: [MotorCmd_() for _ in range(NUM_MOTOR_SLOTS)])
    bms_cmd: BmsCmd_ = field(default_factory=BmsCmd_)
    wireless_remote: t.array[t.uint8, 40] = _zeros(40)
    led: t.array[t.uint8, NUM_LED_BYTES] = _zeros(NUM_LED_BYTES)
    fan: t.array[t.uint8, 2] = _zeros(2)
    gpio: t.uint8 = 0
    reserve: t.uint32 = 0
    crc: t.uint32 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorState_(idl.IdlStruct, typename="unitree_go.msg.dds_.MotorState_"):
    mode: t.uint8 = 0
    q: t.float32 = 0.0
    dq: t.float32 = 0.0
    ddq: t.float32 = 0.0
    tau_est: t.float32 = 0.0
    q_raw: t.float32 = 0.0
    dq_raw: t.float32 = 0.0
    ddq_raw: t.float32 = 0.0
    temperature: t.uint8 = 0
    lost: t.uint32 = 0
    reserve: t.array[t.uint32, 2] = _zeros(2)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class IMUState_(idl.IdlStruct, typename="unitree_go.msg.dds_.IMUState_"):
    quaternion: t.array[t.float32, 4] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    gyroscope: t.array[t.float32, 3] = _zeros(3)
    accelerometer: t.array[t.float32, 3] = _zeros(3)
    rpy: t.array[t.float32, 3] = _zeros(3)
    temperature: t.uint8 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class BmsState_(idl.IdlStruct, typename="unitree_go.msg.dds_.BmsState_"):
    version_high: t.uint8 = 0
    version_low: t.uint8 = 0
    status: t.uint8 = 0
    soc: t.uint8 = 0
    current: t.int32 = 0
    cycle: t.uint16 = 0
    bq_ntc: t.array[t.uint8, 2] = _zeros(2)
    mcu_ntc: t.array[t.uint8, 2] = _zeros(2)
    cell_vol: t.array[t.uint16, 15] = _zeros(15)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class LowState_(idl.IdlStruct, typename="unitree_go.msg.dds_.LowState_"):
    head: t.array[t.uint8, 2] = field(default_factory=lambda: list(HEAD))
    level_flag: t.uint8 = LEVEL_LOW
    frame_reserve: t.uint8 = 0
    sn: t.array[t.uint32, 2] = _zeros(2)
    version: t.array[t.uint32, 2] = _zeros(2)
    bandwidth: t.uint16 = 0
    imu_state: IMUState_ = field(default_factory=IMUState_)
    motor_state: t.array[MotorState_, NUM_MOTOR_SLOTS] = field(
        default_factory=lambda: [MotorState_() for _ in range(NUM_MOTOR_SLOTS)])
    bms_state: BmsState_ = field(default_factory=BmsState_)
    foot_force: t.array[t.int16, 4] = _zeros(4)
    foot_force_est: t.array[t.int16, 4] = _zeros(4)
    tick: t.uint32 = 0
    wireless_remote: t.array[t.uint8, 40] = _zeros(40)
    bit_flag: t.uint8 = 0
    adc_reel: t.float32 = 0.0
    temperature_ntc1: t.uint8 = 0
    temperature_ntc2: t.uint8 = 0
    power_v: t.float32 = 0.0
    power_a: t.float32 = 0.0
    fan_frequency: t.array[t.uint16, 4] = _zeros(4)
    reserve: t.uint32 = 0
    crc: t.uint32 = 0


# -- the SDK's request/response RPC (unitree_api), used for the motion switcher ---------------
@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestIdentity_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestIdentity_"):
    id: t.int64 = 0
    api_id: t.int64 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestLease_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestLease_"):
    id: t.int64 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestPolicy_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestPolicy_"):
    priority: t.int32 = 0
    noreply: bool = False


@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestHeader_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestHeader_"):
    identity: RequestIdentity_ = field(default_factory=RequestIdentity_)
    lease: RequestLease_ = field(default_factory=RequestLease_)
    policy: RequestPolicy_ = field(default_factory=RequestPolicy_)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class Request_(idl.IdlStruct, typename="unitree_api.msg.dds_.Request_"):
    header: RequestHeader_ = field(default_factory=RequestHeader_)
    parameter: str = ""
    binary: t.sequence[t.uint8] = field(default_factory=list)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class ResponseStatus_(idl.IdlStruct, typename="unitree_api.msg.dds_.ResponseStatus_"):
    code: t.int32 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class ResponseHeader_(idl.IdlStruct, typename="unitree_api.msg.dds_.ResponseHeader_"):
    identity: RequestIdentity_ = field(default_factory=RequestIdentity_)
    status: ResponseStatus_ = field(default_factory=ResponseStatus_)


@dataclass
@annotate.final
@annotate.autoid("sequential")
class Response_(idl.IdlStruct, typename="unitree_api.msg.dds_.Response_"):
    header: ResponseHeader_ = field(default_factory=ResponseHeader_)
    data: str = ""
    binary: t.sequence[t.uint8] = field(default_factory=list)


def request(api_id: int, request_id: int, parameter: dict | None = None) -> Request_:
    """A motion-switcher request (JSON parameter, no lease, normal priority)."""
    return Request_(RequestHeader_(RequestIdentity_(request_id, api_id)), json.dumps(parameter or {}))


# -- CRC of LowCmd_ ---------------------------------------------------------------------------
# The C struct of LowCmd_ (little-endian, natural alignment): 812 bytes, the crc in the last 4.
_LOWCMD_C_LAYOUT = struct.Struct("<2B2B2I2IH2x" + "B3x5f3I" * NUM_MOTOR_SLOTS + "4B" + "40B12B2BBx" + "I" + "I")
assert _LOWCMD_C_LAYOUT.size == 812


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        c = byte << 24
        for _ in range(8):
            c = ((c << 1) ^ 0x04C11DB7) if c & 0x80000000 else (c << 1)
        table.append(c & 0xFFFFFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc32_core(words: bytes) -> int:
    """The SDK's crc32_core over little-endian 32-bit words (len(words) % 4 == 0)."""
    if len(words) % 4:
        raise ValueError(f"crc32_core works on whole 32-bit words, got {len(words)} bytes")
    n = len(words) // 4
    data = struct.pack(f">{n}I", *struct.unpack(f"<{n}I", words))  # each word, MSB first
    crc = 0xFFFFFFFF
    for b in data:
        crc = ((crc << 8) & 0xFFFFFFFF) ^ _CRC_TABLE[(crc >> 24) ^ b]
    return crc


def pack_low_cmd(cmd: LowCmd_) -> bytes:
    """The command as the robot's C struct (812 bytes), the layout the CRC is computed on."""
    values = [*cmd.head, cmd.level_flag, cmd.frame_reserve, *cmd.sn, *cmd.version, cmd.bandwidth]
    for m in cmd.motor_cmd:
        values += [m.mode, m.q, m.dq, m.tau, m.kp, m.kd, *m.reserve]
    values += [cmd.bms_cmd.off, *cmd.bms_cmd.reserve, *cmd.wireless_remote, *cmd.led, *cmd.fan, cmd.gpio,
               cmd.reserve, cmd.crc]
    return _LOWCMD_C_LAYOUT.pack(*values)


def low_cmd_crc(cmd: LowCmd_) -> int:
    """The crc the robot expects in `cmd.crc` (the field's own value does not enter it)."""
    return crc32_core(pack_low_cmd(cmd)[:-4])


# The C struct of LowState_ (little-endian, natural alignment): 1180 bytes, the crc in the last 4.
_LOWSTATE_C_LAYOUT = struct.Struct("<2B2B2I2IH2x" + "13fB3x" + "B3x7fB3x3I" * NUM_MOTOR_SLOTS + "4BiH4B15H"
                                   + "8hI41B3xf2B2x2f4H2I")
assert _LOWSTATE_C_LAYOUT.size == 1180


def pack_low_state(s: LowState_) -> bytes:
    """The state as the robot's C struct (1180 bytes), the layout its CRC is computed on."""
    imu = s.imu_state
    values = [*s.head, s.level_flag, s.frame_reserve, *s.sn, *s.version, s.bandwidth, *imu.quaternion,
              *imu.gyroscope, *imu.accelerometer, *imu.rpy, imu.temperature]
    for m in s.motor_state:
        values += [m.mode, m.q, m.dq, m.ddq, m.tau_est, m.q_raw, m.dq_raw, m.ddq_raw, m.temperature, m.lost, *m.reserve]
    b = s.bms_state
    values += [b.version_high, b.version_low, b.status, b.soc, b.current, b.cycle, *b.bq_ntc, *b.mcu_ntc,
               *b.cell_vol, *s.foot_force, *s.foot_force_est, s.tick, *s.wireless_remote, s.bit_flag, s.adc_reel,
               s.temperature_ntc1, s.temperature_ntc2, s.power_v, s.power_a, *s.fan_frequency, s.reserve, s.crc]
    return _LOWSTATE_C_LAYOUT.pack(*values)


def low_state_crc(s: LowState_) -> int:
    """The crc a LowState_ carries in `s.crc` when it arrived intact."""
    return crc32_core(pack_low_state(s)[:-4])


# -- the wireless remote inside LowState_ -----------------------------------------------------
KEYS = ("R1", "L1", "start", "select", "R2", "L2", "F1", "F2", "A", "B", "X", "Y", "up", "right", "down", "left")
_REMOTE = struct.Struct("<2BH5f16x")


@dataclass(frozen=True)
class Remote:
    """The wireless remote's sticks (each in [-1, 1]) and pressed keys."""

    lx: float = 0.0
    ly: float = 0.0
    rx: float = 0.0
    ry: float = 0.0
    keys: frozenset[str] = frozenset()

    @staticmethod
    def decode(raw) -> "Remote":
        if len(raw) != 40:
            raise ValueError(f"wireless_remote must be 40 bytes, got {len(raw)}")
        _, _, bits, lx, rx, ry, _l2, ly = _REMOTE.unpack(bytes(raw))
        return Remote(lx, ly, rx, ry, frozenset(k for i, k in enumerate(KEYS) if bits >> i & 1))

    def encode(self) -> list[int]:
        bits = sum(1 << i for i, k in enumerate(KEYS) if k in self.keys)
        return list(_REMOTE.pack(0, 0, bits, self.lx, self.rx, self.ry, 0.0, self.ly))


# -- DDS participants ---------------------------------------------------------------------------
_INTERFACE_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.:-")


def dds_config(interface: str) -> str:
    """Cyclone DDS configuration bound to network interface `interface` (the robot's: e.g. eth0).
    On the loopback interface (a simulated robot on this machine) discovery goes both ways: by
    multicast, which Linux's lo carries though it does not flag it, as the Unitree SDK's own
    `ChannelFactoryInitialize(0, "lo")` discovers (what SDK-based simulators use), and by unicast to
    127.0.0.1, for a peer that has multicast off."""
    if not interface or not set(interface) <= _INTERFACE_CHARS:
        raise ValueError(f"network interface {interface!r}: expected a name such as eth0 or lo")
    general = f'<Interfaces><NetworkInterface name="{interface}"/></Interfaces>'
    discovery = ""
    if interface == "lo":
        general = f'<Interfaces><NetworkInterface name="{interface}" multicast="true"/></Interfaces>'
        discovery = ("<Discovery><ParticipantIndex>auto</ParticipantIndex>"
                     '<Peers><Peer address="127.0.0.1"/></Peers></Discovery>')
    return f'<CycloneDDS><Domain Id="any"><General>{general}</General>{discovery}</Domain></CycloneDDS>'


def open_participant(domain_id: int, interface: str):
    """(domain, participant) on `domain_id` over `interface`; keep both alive while in use."""
    from cyclonedds.domain import Domain, DomainParticipant

    if not (isinstance(domain_id, int) and 0 <= domain_id <= 232):
        raise ValueError(f"DDS domain id {domain_id!r}: expected an integer in [0, 232] (the Go2 uses 0)")
    config = dds_config(interface)
    present = [name for _, name in socket.if_nameindex()]
    if interface not in present:
        raise ValueError(f"network interface {interface!r} does not exist on this machine; expected one of "
                         f"{present} (the one facing the robot, or lo for the simulated robot)")
    domain = Domain(domain_id, config)
    return domain, DomainParticipant(domain_id)
