"""The key space under ``comets/<mission>/`` (see docs/blackboard.md).

Keys here are relative to the mission prefix; the blackboard adds ``comets/<mission>/``.
Every key has exactly one writer, named in the comment, so access control can name its owner.
"""

from __future__ import annotations


def uav_pose(uav: str) -> str:  # writer: vehicle node <uav>
    return f"uav/{uav}/pose"


def uav_firesensor(uav: str) -> str:  # writer: vehicle node <uav>
    return f"uav/{uav}/firesensor"


def uav_frame(uav: str, cam: str) -> str:  # writer: vehicle node <uav>
    return f"uav/{uav}/cam/{cam}/frame"


def uav_task(uav: str) -> str:  # writer: control centre
    return f"uav/{uav}/task"


def aiip_measures(uav: str, cam: str) -> str:  # writer: AIIP node of <uav>/<cam>
    return f"aiip/{uav}/{cam}/measures"


def aiip_view(uav: str, cam: str) -> str:  # writer: AIIP node of <uav>/<cam>
    return f"aiip/{uav}/{cam}/view"


def aiip_stabilized(uav: str, cam: str) -> str:  # writer: AIIP node of <uav>/<cam>
    return f"aiip/{uav}/{cam}/stabilized"


def aiip_frame_ack(uav: str, cam: str) -> str:  # writer: AIIP node of <uav>/<cam>
    return f"aiip/{uav}/{cam}/frame_ack"


def uav_channel(uav: str, cam: str) -> str:  # writer: vehicle node <uav>
    return f"uav/{uav}/cam/{cam}/channel"


def control_channel(uav: str, cam: str) -> str:  # writer: control centre
    return f"control/channel/{uav}/{cam}"


def dacle_alarm(alarm_id: int | str) -> str:  # writer: DACLE node
    return f"dacle/alarms/{alarm_id}"


DACLE_GRID = "dacle/grid"  # writer: DACLE node
DACLE_EVENTS = "dacle/events"  # writer: DACLE node
CLOCK = "clock"  # writer: simulator
