"""The AR.Drone 2.0 link: the SDK protocol codecs (the client and emulator build on them)."""
