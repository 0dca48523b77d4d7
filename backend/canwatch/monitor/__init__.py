"""Pure bus monitoring: bus load, expected-device roster. No web imports, no I/O but file loads."""
