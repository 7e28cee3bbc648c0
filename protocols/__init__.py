"""Wire formats of the TASR links: codecs and timing models only, no I/O.

MAVLink 2 on the Jetson ↔ STM32 UART (pymavlink ``common`` dialect), the STM32 ↔ plant
CAN bus defined by one DBC file (cantools), and the link timing model (UART byte time,
CAN frame bits with worst-case stuffing, per-tick budgets at the 0.02 s period).
"""
