"""
A publisher that knows whether anyone listens without asking the middleware each frame.

The nodes fill and write a message only for a topic some subscription has matched (a
message nobody matched reaches nobody). ``Publisher.get_subscription_count`` answers
that by asking the middleware on every call: the driver asked twelve times a frame,
about 90 us of CPU a frame at 50 Hz on the test host (issue 16). The publication-
matched QoS event carries the same count whenever it changes; :class:`MatchedPublisher`
keeps it from the event, and a frame only reads an attribute.
"""

from rclpy.event_handler import PublisherEventCallbacks


class MatchedPublisher:
    """
    ``node.create_publisher(msg_type, topic, qos)`` and its count of matched subscriptions.

    ``subscriptions`` follows the matched events, which the node's executor runs (a node
    nobody spins keeps 0 and so publishes nothing); any thread may read it.
    ``publisher`` is the rclpy publisher; the default QoS event handlers (incompatible
    QoS and type) stay as rclpy makes them.
    """

    def __init__(self, node, msg_type, topic, qos):
        self.subscriptions = 0
        self.publisher = node.create_publisher(
            msg_type, topic, qos, event_callbacks=PublisherEventCallbacks(matched=self._matched))

    def _matched(self, status):
        self.subscriptions = status.current_count

    def publish(self, message):
        """Publish ``message`` (whether or not anyone has matched)."""
        self.publisher.publish(message)
