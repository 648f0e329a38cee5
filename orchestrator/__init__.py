"""Co-simulation master, scenario files and the uavform command line."""
