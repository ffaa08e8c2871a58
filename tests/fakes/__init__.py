"""Faithful fakes of the real cell's devices, run as subprocesses by the hardware tests."""
