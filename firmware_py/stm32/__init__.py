"""STM32F4 low-level firmware, as an executable specification of the C firmware."""
