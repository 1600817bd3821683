"""The Dolly Studio server: settings, data layer, REST and WebSocket API, teleop, 3D views, CLI."""
