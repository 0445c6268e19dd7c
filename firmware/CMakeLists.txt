# firmware/: elbowd wires hal/, drivers/ and core/ together.
