"""Online monitoring: the diagnosis rolled through a growing record, alarms, timelines."""

from mpmkit.monitoring._monitor import Monitor, MonitorSettings, WindowResult

__all__ = ["Monitor", "MonitorSettings", "WindowResult"]
