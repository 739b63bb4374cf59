"""Malformed register ops are refused with a message naming them."""

import pytest

from hil_interface.client import normalize_op
from v15base.errors import UserError


@pytest.mark.parametrize("op", [("w", 0x00FC0281, 8.0, 1), ("r", 0x00FC0000, 16.0),
                                ("r", 0x00FC0000, True), ("w", 0x00FC0281, 8, 1.0)])
def test_non_integer_width_or_value_is_a_user_error(op):
    with pytest.raises(UserError, match="op #1"):
        normalize_op(op)
