"""Who publishes on an input topic (actuator commands, base motion): matched publishers, and those whose QoS
cannot connect.

The input subscriptions are served by the sim's own loop (step_loop.py), in a callback group no executor
runs, so rclpy's default QoS event handlers on them would never fire: a best-effort publisher would stay
unconnected without a word. Here the subscription's events are handled in the node's default callback group
(the executor the loop polls every 10 ms) instead:

- `matched`: the number of publishers actually connected (QoS-compatible) changes; the owner is told when the
  last one is gone and when one comes (back), e.g. to stop or resume waiting in lockstep;
- `incompatible_qos`: a publisher offers a QoS the subscription cannot take (e.g. best effort against this
  reliable subscription): logged as an error naming the policy, counted for /diagnostics;
- `incompatible_type`: a publisher of another message type on the topic: logged.
"""
from __future__ import annotations

from typing import Callable, Optional

from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.qos import qos_policy_name_from_kind

#: The events are handled here, not by handlers rclpy would create with the subscription.
NO_DEFAULT_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)


class PublisherWatch:
    """Watches one input subscription (an actuator's by default; `who` publishes on it, `type_name` is its
    message type, for the log). `on_connected(index, connected)` is called with the owner's `index` when the
    number of matched publishers goes from 0 to more (True) or back to 0 (False)."""

    def __init__(self, node, subscription, index, label: str,
                 on_connected: Optional[Callable[[object, bool], None]] = None, *, who: str = 'a controller',
                 type_name: str = 'geometry_msgs/msg/WrenchStamped'):
        self._node = node
        self._sub = subscription
        self.index = index
        self.label = label
        self._on_connected = on_connected
        self._who, self._type_name = who, type_name
        self.topic = subscription.topic_name
        self.matched: Optional[int] = None          # None: the middleware has no matched event
        self.incompatible_qos = 0
        self.incompatible_policy = ''
        callbacks = SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible_qos,
                                               incompatible_type=self._on_incompatible_type,
                                               matched=self._on_matched, use_default_callbacks=False)
        try:
            self._handlers = callbacks.create_event_handlers(node.default_callback_group, subscription.handle,
                                                             self.topic)
        except UnsupportedEventTypeError:     # (matched is unsupported on some middlewares): QoS events only
            callbacks.matched = None
            self._handlers = callbacks.create_event_handlers(node.default_callback_group, subscription.handle,
                                                             self.topic)
        for handler in self._handlers:
            node.add_waitable(handler)

    @property
    def connected(self) -> bool:
        """A publisher is connected (matched: QoS-compatible); the graph's count where there is no event."""
        if self.matched is None:
            return self._sub.get_publisher_count() > 0
        return self.matched > 0

    def _on_matched(self, status) -> None:
        was = bool(self.matched)
        self.matched = status.current_count
        now = self.matched > 0
        log = self._node.get_logger()
        if now and not was:
            log.info(f'{self.label}: {self._who} connected on {self.topic}')
        elif was and not now:
            log.warning(f'{self.label}: the last publisher on {self.topic} is gone')
        if now != was and self._on_connected is not None:
            self._on_connected(self.index, now)

    def _on_incompatible_qos(self, status) -> None:
        self.incompatible_qos = status.total_count
        self.incompatible_policy = qos_policy_name_from_kind(status.last_policy_kind)
        self._node.get_logger().error(
            f'{self.label}: a publisher on {self.topic} offers an incompatible QoS ({self.incompatible_policy}): '
            'none of its messages reach the sim. The topic needs reliable, volatile or transient-local '
            '(docs/controllers.md, "Topics and QoS")')

    def _on_incompatible_type(self, status) -> None:
        self._node.get_logger().error(f'{self.label}: a publisher on {self.topic} has another message type: '
                                      f'none of its messages reach the sim ({self._type_name})')

    def diagnostics(self) -> dict:
        return {'publishers_connected': self.matched if self.matched is not None else
                self._sub.get_publisher_count(),
                'publishers_incompatible_qos': self.incompatible_qos,
                'incompatible_qos_policy': self.incompatible_policy or '-'}

    @property
    def problem(self) -> Optional[str]:
        """A WARN text for /diagnostics, or None."""
        if self.incompatible_qos:
            return (f'{self.incompatible_qos} publisher(s) with an incompatible QoS seen '
                    f'({self.incompatible_policy})')
        return None

    def close(self) -> None:
        for handler in self._handlers:
            self._node.remove_waitable(handler)
            handler.destroy()
        self._handlers = []
