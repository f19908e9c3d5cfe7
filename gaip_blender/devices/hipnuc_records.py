"""HiPNUC record layouts: the tagged records inside a frame's payload, as the vendor defines them.

Sources (GitHub, organisation hipnuc; docs/hipnuc-protocol.md has the tables and more detail):
- 0x91: products `drivers/hipnuc_dec.h` struct `hi91_t`, products
  `examples/python/parsers/hipnuc_serial_parser.py` `hipnuc_parser._parse_hi91`;
- 0x62: Uranus `Uranus/serial/IMU/IMUData.cs` `IMUData.Decode` (case kItemGWSOL), products (2024
  history) `examples/ROS2/serial_imu_ws/src/serial_imu/src/ch_serial.c` `parse_data` (KItemGWSOL);
- legacy 0x61, 0x71, 0x75 and the sizes of the other legacy records: Uranus `IMUData.cs`
  `IMUData.Decode` (kItemExtend, kItemRFQuat, kItemRFAcc...).

All little-endian. Acceleration is what the accelerometer reads (gravity included), in g.
"""
import math
import struct

TAG_HI91, TAG_GW, TAG_EXT, TAG_RF_QUAT, TAG_RF_ACC = 0x91, 0x62, 0x61, 0x71, 0x75
TAG_NULL = 0x00             # hi91_t: "if tag = 0x00, means that this packet is null"

# tag, id, status, temperature, air pressure Pa, system_time ms, acc g, gyr deg/s, mag uT,
# roll pitch yaw deg, quaternion w x y z. hi91_t has a u16 main_status at +1; IMUData.Decode and
# ch_serial.c read its low byte as the node id.
HI91 = struct.Struct("<BBBbfI3f3f3f3f4f")    # 76 bytes
GW_HEADER = struct.Struct("<BBB5x")        # 0x62, gateway id, node count, 5 reserved
EXT = struct.Struct("<BxBB")               # 0x61, n/a, gateway id, slot count
RF_QUAT = struct.Struct("<4f")             # one slot of 0x71: w x y z
RF_ACC = struct.Struct("<3h")              # one slot of 0x75 (and 0x72, 0x78): x y z int16
RF_ACC_LSB_G = 0.001
LEGACY_DEFAULT_SLOTS = 8    # IMUData.Decode's node_num when no 0x61 says otherwise

# Records we do not use but whose size the vendor defines, so they are stepped over whole (their
# data bytes are not scanned for tags). Single-module legacy records (IMUData.Decode):
_FIXED_SIZES = {0x90: 2, 0xD9: 13, 0xD1: 17, 0xE0: 5, 0xF0: 5,
                **{t: 7 for t in (0xA0, 0xA1, 0xA2, 0xA5, 0xA6, 0xB0, 0xB1, 0xB2, 0xC0, 0xC1, 0xC2, 0xD0)}}
_PER_SLOT_6 = (TAG_RF_ACC, 0x72, 0x78)     # legacy per-slot int16 triples: acc, Euler, gyro


def record_size(p, k, slots):
    """Bytes of the record starting at p[k], or None for a tag the vendor does not define here.
    A 0x62 whose header is cut off reports its header size (the caller sees the overrun)."""
    tag = p[k]
    if tag == TAG_HI91:
        return HI91.size
    if tag == TAG_GW:
        return GW_HEADER.size + (HI91.size * p[k + 2] if k + 2 < len(p) else 0)
    if tag == TAG_EXT:
        return EXT.size
    if tag == TAG_RF_QUAT:
        return 1 + RF_QUAT.size * slots
    if tag in _PER_SLOT_6:
        return 1 + RF_ACC.size * slots
    return _FIXED_SIZES.get(tag)


def gw_records(p, k):
    """The 0x91 records (tuples of HI91's fields) of the 0x62 record at p[k]; tag 0x00 ones included."""
    n = p[k + 2]
    return [HI91.unpack_from(p, k + GW_HEADER.size + i * HI91.size) for i in range(n)]


def ext_slots(p, k):
    return EXT.unpack_from(p, k)[2]


def rf_slots(p, k, item, slots):
    return [item.unpack_from(p, k + 1 + i * item.size) for i in range(slots)]


def euler_deg(q):
    """(roll, pitch, yaw) degrees with R = Rz(yaw) Rx(pitch) Ry(roll): pitch about x, roll about y.
    That is the convention the vendor's own example 0x91 frame satisfies (its Euler angles and its
    quaternion agree to 2e-5 deg this way, and by 3 deg as Rz Ry Rx, the order a user guide states)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * y - x * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * x + y * z))))
    yaw = math.atan2(2 * (w * z - x * y), 1 - 2 * (x * x + z * z))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def pack_hi91(node_id, quat, acc_g, gyr_dps=(0.0, 0.0, 0.0), mag_ut=(0.0, 0.0, 0.0), system_time_ms=0,
              temperature=25, pressure=0.0, tag=TAG_HI91):
    q = [float(c) for c in quat]
    return HI91.pack(tag, int(node_id), 0, int(temperature), float(pressure), int(system_time_ms) & 0xFFFFFFFF,
                     *map(float, acc_g), *map(float, gyr_dps), *map(float, mag_ut), *euler_deg(q), *q)


def pack_gw(records, gateway_id=0):
    records = list(records)
    return GW_HEADER.pack(TAG_GW, gateway_id, len(records)) + b"".join(records)


def pack_legacy(slots, gateway_id=0):
    """slots: [(quat wxyz, acc g) or None for an empty slot] in slot order -> 0x61 + 0x71 + 0x75."""
    quat, acc = bytearray([TAG_RF_QUAT]), bytearray([TAG_RF_ACC])
    for s in slots:
        q, a = s if s is not None else ((0.0,) * 4, (0.0,) * 3)
        quat += RF_QUAT.pack(*map(float, q))
        acc += RF_ACC.pack(*(int(max(-32768, min(32767, round(v / RF_ACC_LSB_G)))) for v in a))
    return EXT.pack(TAG_EXT, gateway_id, len(slots)) + bytes(quat) + bytes(acc)
