"""The drive layer: motor drives on a CAN bus, and emulators of them backed by a scenario's virtual machine.

Layered as CORC (the CANopen Robot Controller) layers a machine, with what it does wrong put right:

- :mod:`~smartgym.hardware.cia402` and :mod:`~smartgym.hardware.odrive`: the protocols as pure codecs (no bus): the
  CiA 402 state machine with all eight states, decoded from the statusword, and the ODrive CAN simple frames;
- :mod:`~smartgym.hardware.units`: a drive's settings, validated, and the conversions SI <-> drive units;
- :mod:`~smartgym.hardware.bus`: a python-can bus by name (``virtual``, ``udp_multicast``, ``socketcan``...);
- :mod:`~smartgym.hardware.drive`: the :class:`~smartgym.hardware.drive.Drive` protocol and its two backends, CiA 402
  on ``canopen`` and the ODrive on ``python-can``;
- :mod:`~smartgym.hardware.emulator`: a CiA 402 drive and an ODrive that answer as the real ones do, their motor and
  load being :class:`smartgym.VirtualMachine` of a scenario.

The codecs and the units need only the standard library; the bus, the drives and the emulators need the ``[hw]``
extra (python-can, canopen, msgpack), which ``import smartgym`` never loads.
"""
