"""Where the hardware and the software meet: register addresses and bit layouts, the CAN register protocol, its client and transports."""
