"""pyserial URL handlers of firmware_sim (``sim://bus-N``), registered in
``serial.protocol_handler_packages`` on ``import firmware_sim``."""
