"""REST + WebSocket API of ``canwatch serve`` (FastAPI); protocol in docs/protocol.md."""
