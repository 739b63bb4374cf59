"""The CAN register protocol: one bus transaction per 8-byte CAN frame
(docs/can_protocol.md).

Identifier (29-bit, extended)::

    bits 28..24  protocol 0x0A (other traffic on the bus is ignored)
    bit  23      0 = request (controller -> emulator), 1 = response
    bits 22..16  node (the emulator's node number, 0-127)
    bits 15..0   tag (chosen by the client, echoed in the response)

Data (8 bytes, big-endian as on the VME bus)::

    byte 0     request: op << 4 | width code   (op 1 read, 2 write; width 1 = 8, 2 = 16 bit)
               response: status << 4 | width code (status 1 read ok, 2 write ok, 0xF error)
    bytes 1-4  address
    bytes 5-6  value (write: the value written; read response: the value read)
    byte 7     request: 0 (reserved); response: error code (0 = none, see BusErrorCode)

>>> arb, data = encode_request(node=1, tag=7, op=OP_READ, addr=0x00FC0000, width=16)
>>> hex(arb), data.hex()
('0xa010007', '1200fc0000000000')
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from hil_interface.registers import WRITTEN, BusError, RegisterResult

__all__ = [
    "MalformedFrame",
    "OP_READ",
    "OP_WRITE",
    "PROTOCOL",
    "Request",
    "Response",
    "STATUS_ERROR",
    "STATUS_READ_OK",
    "STATUS_WRITE_OK",
    "decode_request",
    "decode_response",
    "encode_request",
    "encode_response",
    "is_ours",
    "pack_frame",
    "parse_request",
    "request_id",
    "response_id",
    "send_messages",
    "split_id",
    "unpack_frame",
]

PROTOCOL = 0x0A
PROTOCOL_SHIFT = 24
RESPONSE_FLAG = 1 << 23
NODE_SHIFT = 16
NODE_MAX = 0x7F
TAG_MAX = 0xFFFF

OP_READ, OP_WRITE = 0x1, 0x2
STATUS_READ_OK, STATUS_WRITE_OK, STATUS_ERROR = 0x1, 0x2, 0xF
WIDTH_CODE = {8: 0x1, 16: 0x2}
CODE_WIDTH = {0x1: 8, 0x2: 16}

_FRAME = struct.Struct(">BIHB")


class MalformedFrame(ValueError):
    """A frame of this protocol that cannot be a valid request or response."""

    def __init__(self, reason: str, addr: int = 0, width_code: int = 0):
        super().__init__(reason)
        self.addr = addr
        self.width_code = width_code


@dataclass(frozen=True)
class Request:
    tag: int
    op: int          # OP_READ or OP_WRITE
    addr: int
    width: int       # 8 or 16
    value: int = 0   # unsigned pattern


@dataclass(frozen=True)
class Response:
    tag: int
    status: int      # STATUS_*
    addr: int
    width: int       # 8, 16, or 0 if the request's width was unreadable
    value: int
    error: int       # 0 or a BusErrorCode

    def result(self) -> RegisterResult:
        """The access's outcome: the value read, a write done, or the :class:`BusError`."""
        if self.status == STATUS_ERROR:
            return RegisterResult(error=BusError.from_code(self.addr, self.error))
        return RegisterResult(self.value) if self.status == STATUS_READ_OK else WRITTEN


def request_id(node: int, tag: int) -> int:
    return (PROTOCOL << PROTOCOL_SHIFT) | (node << NODE_SHIFT) | tag


def response_id(node: int, tag: int) -> int:
    return (PROTOCOL << PROTOCOL_SHIFT) | RESPONSE_FLAG | (node << NODE_SHIFT) | tag


def is_ours(arbitration_id: int, is_extended: bool) -> bool:
    return is_extended and arbitration_id >> PROTOCOL_SHIFT == PROTOCOL


def split_id(arbitration_id: int) -> tuple[bool, int, int]:
    """(is_response, node, tag) of one of our identifiers."""
    return (bool(arbitration_id & RESPONSE_FLAG), (arbitration_id >> NODE_SHIFT) & NODE_MAX,
            arbitration_id & TAG_MAX)


def encode_request(node: int, tag: int, op: int, addr: int, width: int,
                   value: int = 0) -> tuple[int, bytes]:
    """(arbitration id, 8 data bytes) of one transaction."""
    if not 0 <= node <= NODE_MAX:
        raise ValueError(f"node {node} outside 0..{NODE_MAX}")
    return request_id(node, tag & TAG_MAX), _FRAME.pack(
        (op << 4) | WIDTH_CODE[width], addr, value & 0xFFFF, 0)


def pack_frame(head: int, addr: int, value: int, last: int) -> bytes:
    """The 8 data bytes: head, address, value, last byte."""
    return _FRAME.pack(head, addr, value, last)


def unpack_frame(data) -> tuple[int, int, int, int]:
    """(head, address, value, last byte) of 8 data bytes, or :class:`MalformedFrame`."""
    if len(data) != 8:
        raise MalformedFrame(f"{len(data)} data bytes, expected 8")
    return _FRAME.unpack(data)


def parse_request(data) -> tuple[int, int, int, int]:
    """(op, addr, width, value) of a request's data, or :class:`MalformedFrame`."""
    if len(data) != 8:
        raise MalformedFrame(f"{len(data)} data bytes, expected 8")
    head, addr, value, reserved = _FRAME.unpack(data)
    op, wcode = head >> 4, head & 0x0F
    if wcode == 0x2 and (op == OP_READ and not value or op == OP_WRITE) and not reserved:
        return op, addr, 16, value   # the common case, checked in one go
    return _checked_request(head, addr, value, reserved)


def decode_request(arbitration_id: int, data: bytes) -> Request:
    """The request of a frame, or :class:`MalformedFrame`."""
    op, addr, width, value = parse_request(bytes(data))
    return Request(arbitration_id & TAG_MAX, op, addr, width, value)


def _checked_request(head: int, addr: int, value: int, reserved: int) -> tuple[int, int, int, int]:
    op, wcode = head >> 4, head & 0x0F
    if op not in (OP_READ, OP_WRITE):
        raise MalformedFrame(f"unknown operation {op:#x}", addr, wcode)
    if wcode not in CODE_WIDTH:
        raise MalformedFrame(f"unknown width code {wcode:#x}", addr, wcode)
    width = CODE_WIDTH[wcode]
    if reserved:
        raise MalformedFrame(f"reserved byte 7 is {reserved:#04x}, expected 0", addr, wcode)
    if op == OP_READ and value:
        raise MalformedFrame("a read request carries a value", addr, wcode)
    if width == 8 and value > 0xFF:
        raise MalformedFrame(f"value {value:#06x} does not fit an 8-bit write", addr, wcode)
    return op, addr, width, value


def encode_response(node: int, tag: int, status: int, addr: int, width_code: int,
                    value: int = 0, error: int = 0) -> tuple[int, bytes]:
    return response_id(node, tag), _FRAME.pack((status << 4) | (width_code & 0x0F), addr & 0xFFFFFFFF,
                                               value & 0xFFFF, error & 0xFF)


def decode_response(arbitration_id: int, data: bytes) -> Response:
    if len(data) != 8:
        raise MalformedFrame(f"{len(data)} data bytes, expected 8")
    head, addr, value, error = _FRAME.unpack(bytes(data))
    status, wcode = head >> 4, head & 0x0F
    if status not in (STATUS_READ_OK, STATUS_WRITE_OK, STATUS_ERROR):
        raise MalformedFrame(f"unknown response status {status:#x}", addr, wcode)
    return Response(arbitration_id & TAG_MAX, status, addr, CODE_WIDTH.get(wcode, 0), value, error)


def send_messages(bus, messages: list) -> None:
    """Put several CAN messages on ``bus`` in one go where the bus can
    (``send_many``: the Zenoh bus publishes them as one sample), else one by
    one."""
    send_many = getattr(bus, "send_many", None)
    if send_many is not None and len(messages) > 1:
        send_many(messages)
    else:
        for m in messages:
            bus.send(m)
