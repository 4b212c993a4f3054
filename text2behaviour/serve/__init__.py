"""`t2b serve`: HTTP/WebSocket server and browser viewer (imports pipeline; nothing imports serve)."""
