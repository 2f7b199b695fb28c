"""Running the companion as a system service: the systemd unit and its installer (unit.py),
sd_notify readiness and watchdog (notify.py), flight-log rotation (rotation.py), and the
supervisor that the control loop ticks (supervisor.py: watchdog feed, health reports)."""
