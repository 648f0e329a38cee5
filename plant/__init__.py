"""Tilt-rotor UAV plant model and its FMI 2.0 Co-Simulation FMU."""
