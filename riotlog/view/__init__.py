"""The viewers' side: live replay over a WebSocket and Foxglove / Lichtblick layouts."""
