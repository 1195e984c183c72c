"""rosbag2 recording (MCAP, Jazzy typestore, rosbags): the bag writer, reader and recovery."""

from biped_balance.recording.mcap import McapError, McapScan, TopicMessage, iter_mcap_messages
from biped_balance.recording.reader import bag_summary, read_messages
from biped_balance.recording.recover import recover_bag
from biped_balance.recording.writer import (
    DEFAULT_CHUNK_BYTES,
    LATCHED_TOPICS,
    STATE_KEY,
    BagWriter,
)
from biped_common.messages.cdr import (  # their home since the bridge publishes CDR too
    Float64MultiArrayEncoder,
    JointStateEncoder,
    Vector3LikeEncoder,
    WrenchStampedEncoder,
    stamp_ns_of,
)

__all__ = [
    'DEFAULT_CHUNK_BYTES',
    'LATCHED_TOPICS',
    'STATE_KEY',
    'BagWriter',
    'Float64MultiArrayEncoder',
    'JointStateEncoder',
    'McapError',
    'McapScan',
    'TopicMessage',
    'Vector3LikeEncoder',
    'WrenchStampedEncoder',
    'bag_summary',
    'iter_mcap_messages',
    'read_messages',
    'recover_bag',
    'stamp_ns_of',
]
