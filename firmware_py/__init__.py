"""TASR firmware, both sides of the split.

``firmware_py.reference`` is the float64 golden model of the control law (TDs-LESO-BSC and
the BSC baseline), ``firmware_py.jetson`` the companion-computer planner, and
``firmware_py.stm32`` the fixed-point low-level firmware. Nothing here imports
``sim_plant`` or ``hil_bridge``: the firmware talks to the world through the HAL
interfaces of :mod:`firmware_py.stm32.hal`.
"""
