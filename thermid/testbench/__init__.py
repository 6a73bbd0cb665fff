"""Testbench: synthetic test days in the raw formats of a real one.

``sensors`` holds the measurement models (lag, noise, resolution, DBC quantisation,
CAN timing, logger clocks, miscalibration); ``writers`` turns a 1 Hz truth table into
a raw test-day folder (docs/architecture.md). Scenario generation from ``thermid.sim``
is added separately; the testbench never writes the lake.
"""
