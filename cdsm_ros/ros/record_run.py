"""``cdsm record``'s ROS part: one recorder node until a signal or the end of ``--duration``.

The command line (:mod:`cdsm_ros.cli.record`) parses and prints; this module runs the node
through :class:`cdsm_ros.ros.runtime.Runtime`, so Ctrl-C and SIGTERM close the bag the same
way at any moment (``metadata.yaml`` written) and the command still reports the counts.
"""

from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable, Dict, List, Optional, Sequence

from rclpy.context import Context

from cdsm_ros.ros.recorder import Recorder
from cdsm_ros.ros.runtime import Runtime


class Deadline:
    """When ``--duration`` is over: ``duration`` seconds after the first message.

    Parameters
    ----------
    duration : float or None
        Seconds to record from the first message; None: no end.
    """

    def __init__(self, duration: Optional[float]):
        self.duration = duration

    def over(self, first_message: Optional[float], now: float) -> bool:
        """Return True once ``now`` is ``duration`` s past ``first_message`` (monotonic s)."""
        return (self.duration is not None and first_message is not None
                and now >= first_message + self.duration)


@dataclass
class Recording:
    """What a finished recording wrote.

    Attributes
    ----------
    bag : str
        The bag directory (closed: ``metadata.yaml`` written).
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    counts : dict of str to int
        Messages written per recorded topic.
    not_seen : list of str
        Requested topics without any message.
    """

    bag: str
    storage: str
    counts: Dict[str, int]
    not_seen: List[str]


def record(output: str, topics: Optional[Sequence[str]] = None, storage: str = 'mcap',
           duration: Optional[float] = None,
           on_start: Optional[Callable[[], None]] = None) -> Optional[Recording]:
    """Record ``topics`` into the new bag ``output`` until a signal or ``duration``.

    Parameters
    ----------
    output : str
        Bag directory to create.
    topics : sequence of str, optional
        Topics to record (default: the suite's, :data:`cdsm_ros.topics.SUITE_TOPICS`).
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    duration : float, optional
        Seconds to record from the first message received (None: until a signal).
    on_start : callable, optional
        Called once the bag is open and the recorder subscribes (to tell the user).

    Returns
    -------
    Recording or None
        The closed bag's counts; None if the command was stopped before a recorder existed
        (a KeyboardInterrupt off the main thread).

    Raises
    ------
    ValueError
        The recorder refused its parameters (e.g. the bag exists); nothing is left open.
    """
    context = Context()
    deadline = Deadline(duration)
    result: Optional[Recording] = None
    with Runtime('cdsm record', context=context, logger_name='cdsm') as rt:
        recorder = rt.add(lambda: Recorder(output, topics or None, storage, context=context))
        if on_start is not None:
            on_start()
        rt.spin(lambda: deadline.over(recorder.first_message_time, time.monotonic()))
        counts = recorder.counts
        path = recorder.close()
        result = Recording(str(path), storage, counts,
                           [t for t in recorder.topics if t not in counts])
    return result
