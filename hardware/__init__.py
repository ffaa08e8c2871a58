"""The real cell: UR5e over ur_rtde, the load cell over serial/Modbus, the depth camera.

Entry point: :func:`hardprobe.hardware.station.make_hardware_station`; configuration in
:mod:`hardprobe.hardware.config` (example: ``hardware/cell.yaml``). Tests run it against the
fakes in ``tests/fakes`` (a fake UR controller speaking the real protocols, a fake load cell).
The device I/O and the safety loops run in their own OS process,
:mod:`hardprobe.hardware.cell_process`.
"""
