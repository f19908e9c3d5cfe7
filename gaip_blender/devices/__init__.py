"""Live IMU devices: port discovery, protocol decoders, reader threads and the 60 Hz rig.

Layers (each its own module, none imports bpy):
- `ports`      find serial ports and open paths or pyserial URLs (socket://, rfc2217://, loop://)
- `sample`     the `Sample` every decoder emits, and the shared gravity/units helpers
- `witmotion`  WitMotion WT901 family decoder (one sensor per port) and config commands
- `gaip_line`  our own text line protocol for DIY hubs (docs/gaip-line-protocol.md)
- `hipnuc`     HiPNUC HI221 hub, up to 8 nodes on one port, binary frames (docs/hipnuc-protocol.md)
- `hipnuc_records` the vendor's HiPNUC record layouts (0x91, 0x62, legacy 0x61/0x71/0x75)
- `reader`     one thread per port: read, timestamp on arrival, decode, hand off without blocking
- `rig`        assemble samples of all ports into rig frames (policy in docs/live-capture.md)
- `simulator`  real bytes over real pseudo-terminals, with mounting/world-frame/noise like hardware
"""
