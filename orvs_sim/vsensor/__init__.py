"""Virtual sensor: bench geometry + time-domain front-end model + the firmware
host port, producing the sensor's MAVLink stream on a pseudo-terminal."""
