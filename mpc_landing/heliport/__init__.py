"""The cooperative heliport: serial protocol, driver, simulated MCU, firmware model."""
