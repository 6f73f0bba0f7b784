"""Online monitoring: the diagnosis rolled through a growing record, alarms, timelines.

`Monitor` updates a moving-window estimate of every channel's gain, time constant and
delay ratio as data arrive, and raises alarms (`Alarm`) on persistent directions, with the
start of the change estimated; `Follower` feeds it from a file or folder that grows.
"""

from mpmkit.monitoring._alarms import DIRECTIONS, Alarm, AlarmRule, false_alarm_share
from mpmkit.monitoring._follow import DATA_SUFFIXES, NOT_YET, Follower, data_files
from mpmkit.monitoring._monitor import Monitor, MonitorSettings, WindowResult
from mpmkit.monitoring._plots import plot_timeline, timeline_html

__all__ = [
    "DATA_SUFFIXES",
    "DIRECTIONS",
    "NOT_YET",
    "Alarm",
    "AlarmRule",
    "Follower",
    "Monitor",
    "MonitorSettings",
    "WindowResult",
    "data_files",
    "false_alarm_share",
    "plot_timeline",
    "timeline_html",
]
