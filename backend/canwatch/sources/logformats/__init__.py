"""Our own log readers, one module per format, behind :func:`canwatch.sources.readers.open_log`."""
