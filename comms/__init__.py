"""MAVLink 2 links between UAVs over local UDP with emulated impairments."""
