"""A node's readiness: announced on ``/rths/node_state`` once its endpoints have matched."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from std_msgs.msg import String

from rths_msgs_py.contract import TOPIC_NODE_STATE
from rths_msgs_py.runtime.ros.loop import LoopThread
from rths_msgs_py.runtime.ros.messages import to_status
from rths_msgs_py.runtime.ros.qos import LATCHED_QOS


class ReadinessAnnouncer:
    """Announces on ``/rths/node_state`` when a node's endpoints have matched their peers.

    Args:
        node: The node.
        publishers: ``(publisher, readers expected)`` pairs.
        subscriptions: ``(subscription, writers expected)`` pairs.
        name: The name announced (default: the node's).
        loop: The process's loop thread: its scheduling is announced with the readiness.
        also: Other conditions of the node's readiness, checked with the endpoints at every
            check until all hold (e.g. the compensator's design worker has started).
        describe: Fields announced with the readiness, for the record (the actuator's plant).

    """

    def __init__(
        self,
        node: Any,
        *,
        publishers: Iterable[tuple[Any, int]] = (),
        subscriptions: Iterable[tuple[Any, int]] = (),
        name: str | None = None,
        loop: LoopThread | None = None,
        also: Iterable[Callable[[], bool]] = (),
        describe: dict[str, Any] | None = None,
    ) -> None:
        self._node = node
        self._describe = dict(describe or {})
        self._loop = loop
        self._name = name or node.get_name()
        self._publishers = list(publishers)
        self._subscriptions = list(subscriptions)
        self._also = list(also)
        self._state = node.create_publisher(String, TOPIC_NODE_STATE, LATCHED_QOS)
        self.ready = False
        self._timer = node.create_timer(0.02, self._check)

    def _check(self) -> None:
        if (
            all(p.get_subscription_count() >= n for p, n in self._publishers)
            and all(s.get_publisher_count() >= n for s, n in self._subscriptions)
            and all(condition() for condition in self._also)
        ):
            self.ready = True
            self._timer.cancel()
            state: dict[str, Any] = {**self._describe, 'node': self._name, 'ready': True}
            if self._loop is not None and self._loop.in_force is not None:
                state['realtime'] = self._loop.in_force.as_json()
            self._state.publish(to_status(state))
