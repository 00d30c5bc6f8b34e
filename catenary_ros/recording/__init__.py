"""MCAP recording of catenary_ros runs: writer, loader, recovery, report, CLI commands."""
