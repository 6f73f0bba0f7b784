"""Online monitoring: the diagnosis rolled through a growing record, alarms, timelines.

`Monitor` updates a moving-window estimate of every channel's gain, time constant and
delay ratio as data arrive, and raises alarms (`Alarm`) on persistent directions, with the
start of the change estimated; `Follower` feeds it from a file or folder that grows,
`SqlFollower` from a database table.

Names are imported on first use (`mpmkit._lazy`): Matplotlib only with `plot_timeline`.
"""

from mpmkit._lazy import attach as _attach

__getattr__, __dir__, __all__ = _attach(
    __name__,
    {
        "._alarms": (
            "DIRECTIONS",
            "Alarm",
            "AlarmRule",
            "false_alarm_share",
        ),
        "._follow": (
            "DATA_SUFFIXES",
            "NOT_YET",
            "FollowedFileChanged",
            "Follower",
            "data_files",
        ),
        "._sql_follow": ("SqlFollower",),
        "._opcua": ("OpcUaFollower", "OpcUaSource", "parse_nodes"),
        "._monitor": (
            "Monitor",
            "MonitorSettings",
            "WindowResult",
        ),
        "._watch": (
            "WatchSettings",
            "check_alarm_confidence",
            "check_poll",
            "first_record",
            "run_monitor",
            "no_window_text",
            "summary_line",
            "timeline_files",
            "watch",
        ),
        "._plots": (
            "plot_timeline",
            "timeline_data",
            "timeline_html",
        ),
    },
)
