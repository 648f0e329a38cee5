"""Formation controller: communication graphs, H-infinity synthesis and the formation law."""
