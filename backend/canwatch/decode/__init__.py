"""Pure decoding of FRC CAN frames: ids, heartbeat, error frames. No I/O, no state."""
