"""Frame layout of the CAN register protocol."""

from __future__ import annotations

import struct

import pytest

from hil_interface import protocol as P
from hil_interface.registers import BusErrorCode


def test_identifier_layout():
    arb = P.request_id(node=5, tag=0x1234)
    assert arb == (0x0A << 24) | (5 << 16) | 0x1234
    assert arb < 1 << 29  # fits an extended identifier
    assert P.split_id(arb) == (False, 5, 0x1234)
    assert P.split_id(P.response_id(5, 0x1234)) == (True, 5, 0x1234)
    assert P.is_ours(arb, True) and not P.is_ours(arb, False)
    assert not P.is_ours(0x0B000000, True)


def test_request_bytes_are_big_endian():
    _, data = P.encode_request(1, 0, P.OP_WRITE, 0x00FC0080, 16, 0xFE0C)
    assert data == bytes([0x22, 0x00, 0xFC, 0x00, 0x80, 0xFE, 0x0C, 0x00])
    _, data = P.encode_request(1, 0, P.OP_READ, 0x00FC0301, 8)
    assert data == bytes([0x11, 0x00, 0xFC, 0x03, 0x01, 0, 0, 0])


@pytest.mark.parametrize("op,addr,width,value", [(P.OP_READ, 0x00FC0000, 16, 0),
                                                 (P.OP_WRITE, 0x00FC0301, 8, 0xFF),
                                                 (P.OP_WRITE, 0xFFFFB400, 16, 31)])
def test_request_round_trip(op, addr, width, value):
    arb, data = P.encode_request(3, 77, op, addr, width, value)
    assert P.decode_request(arb, data) == P.Request(77, op, addr, width, value)


def test_response_round_trip():
    arb, data = P.encode_response(3, 9, P.STATUS_ERROR, 0x00FC0001, 1, 0, BusErrorCode.DIRECTION)
    r = P.decode_response(arb, data)
    assert (r.tag, r.status, r.addr, r.width, r.error) == (9, P.STATUS_ERROR, 0x00FC0001, 8, 4)
    assert r.result().error.code == BusErrorCode.DIRECTION


@pytest.mark.parametrize("data,why", [
    (bytes(7), "7 data bytes"),
    (bytes(9), "9 data bytes"),
    (struct.pack(">BIHB", 0x32, 0, 0, 0), "unknown operation"),
    (struct.pack(">BIHB", 0x13, 0, 0, 0), "unknown width"),
    (struct.pack(">BIHB", 0x12, 0, 0, 1), "reserved byte"),
    (struct.pack(">BIHB", 0x12, 0, 5, 0), "read request carries a value"),
    (struct.pack(">BIHB", 0x21, 0x00FC0301, 0x1FF, 0), "does not fit an 8-bit"),
])
def test_malformed_requests(data, why):
    with pytest.raises(P.MalformedFrame, match=why):
        P.decode_request(P.request_id(1, 0), data)
