"""The emulated drone firmware and autopilot behind their protocols, over loopback sockets."""
