"""QoS profiles of the suite's topics."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# State, reference and torque streams: reliable, keep the last 10.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

# Latest weights and gain: a late joiner gets the last value.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

# Listeners that must keep every message of a stream (the probe, the recorder): the same
# QoS as the stream, with a reader history deep enough to ride out a stall of their own
# process, since a lockstep run goes on without them. A reader's depth is its own: it does
# not change compatibility with the writers.
LISTENER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
