"""v15hil: hardware-in-the-loop emulator of the Reis V15 research controller."""
