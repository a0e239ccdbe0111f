"""Simulated devices: the `drivers` interfaces as views on one `SimBench`."""

from sim_backend.devices.amplifier import SimAmplifier
from sim_backend.devices.daq import SimAnalogOutput
from sim_backend.devices.sensor import SimSensor

__all__ = ["SimAmplifier", "SimAnalogOutput", "SimSensor"]
