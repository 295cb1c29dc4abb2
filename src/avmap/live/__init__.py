"""Live lip synthesis: a WebSocket server for audio streams and a microphone page."""
