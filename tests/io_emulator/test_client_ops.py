"""Malformed register ops are refused with a message naming them."""

import pytest

from hil_interface.registers import RegisterRead, RegisterWrite
from v15base.errors import UserError


@pytest.mark.parametrize("make,args", [(RegisterWrite, (0x00FC0281, 8.0, 1)),
                                       (RegisterRead, (0x00FC0000, 16.0)),
                                       (RegisterRead, (0x00FC0000, True)),
                                       (RegisterWrite, (0x00FC0281, 8, 1.0))])
def test_non_integer_width_or_value_is_a_user_error(make, args):
    with pytest.raises(UserError, match=rf"^{make.__name__}\(addr=\d+, width=") as info:
        make(*args)
    assert "\n" not in str(info.value)


def test_ops_are_frozen_values():
    op = RegisterWrite(0x00FC0281, 8, 1)
    assert op == RegisterWrite(0x00FC0281, 8, 1) and hash(op) == hash(RegisterWrite(0x00FC0281, 8, 1))
    assert op != RegisterRead(0x00FC0281, 8)
    with pytest.raises(AttributeError):
        op.value = 2
