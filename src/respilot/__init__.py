"""respilot: teleoperation retargeting for multi-fingered robot hands (the ResPilot method)."""

__version__ = "0.1.0"
