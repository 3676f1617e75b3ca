"""Topic names and the QoS chosen for each (see README's topic table)."""
from collections.abc import Sequence

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

SKELETON = "/bubble/skeleton"
SKELETON_TRUTH = "/bubble/skeleton/ground_truth"
WANDS = "/bubble/wands"
FILM_MESH = "/bubble/film/mesh"
FILM_TOPOLOGY = "/bubble/film/topology"
DROPLETS = "/bubble/droplets"
DIAGNOSTICS = "/diagnostics"
SCENE = "/bubble/scene"
TF_STATIC = "/tf_static"

# Tracking subscribers: sensor-data QoS (best effort, volatile): a lost sample is replaced 33 ms later. Keep 100
# (3 s) so a burst (a stalled publisher catching up, several bodies per camera frame) is not cut to 5.
SKELETON_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
# The skeleton publisher offers reliable (REP-2003: drivers publish reliable, subscribers choose), so default-QoS
# subscribers (a recorder, `ros2 topic echo`) match; the stabilizer and visualizer keep SKELETON_QOS.
SKELETON_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
# Wands drive the simulation step by step: published reliably, kept deep for lossless readers (visualizer,
# recorder, a simulator with lossless:=true for bit-exact replays).
WANDS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# The live simulator keeps only the newest wand pose: rclpy takes one message per subscription per executor
# wait, so a deep queue behind a step slower than the input would never drain (latency grows without bound).
# Skipped messages are counted from the publication sequence numbers (nodes/rates.py SequenceGaps).
WANDS_NEWEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
MESH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
# Topology and configuration: a late joiner must get the current one.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
# /tf_static as tf2_ros offers and reads it (StaticBroadcasterQoS, StaticListenerQoS): reliable, transient local.
TF_STATIC_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF_STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _bag_time(duration: Duration) -> QosTime:
    ns = duration.nanoseconds
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def bag_qos(profile: QoSProfile) -> Qos:
    """A QoS profile as rosbags' Qos, the form metadata.yaml records per publisher (rmw and rosbags share
    the policy numbers; an infinite duration becomes rmw's {sec: 9223372036, nsec: 854775807})."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth), QosReliability(int(profile.reliability)),
               QosDurability(int(profile.durability)), _bag_time(profile.deadline), _bag_time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), _bag_time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def _rcl_time(time: QosTime) -> Duration:
    return Duration(nanoseconds=int(time.sec) * 1_000_000_000 + int(time.nsec))


def profile_from_bag(offer: Qos) -> QoSProfile:
    """A recorded offer (metadata.yaml, rosbags' Qos) as an rclpy profile: the inverse of bag_qos.
    ValueError for a policy no publisher can offer (UNKNOWN)."""
    policies = (offer.history, offer.reliability, offer.durability, offer.liveliness)
    unknown = [type(p).__name__ for p in policies if p.name == "UNKNOWN"]
    if unknown:
        raise ValueError(f"recorded offer has UNKNOWN {', '.join(unknown)}")
    return QoSProfile(history=HistoryPolicy(offer.history.value), depth=int(offer.depth),
                      reliability=ReliabilityPolicy(offer.reliability.value),
                      durability=DurabilityPolicy(offer.durability.value), deadline=_rcl_time(offer.deadline),
                      lifespan=_rcl_time(offer.lifespan), liveliness=LivelinessPolicy(offer.liveliness.value),
                      liveliness_lease_duration=_rcl_time(offer.liveliness_lease_duration),
                      avoid_ros_namespace_conventions=bool(offer.avoid_ros_namespace_conventions))


def request_for_offers(offers: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """A subscription that matches every offer (rosbag2's adapt_request_to_offers): reliable only if all
    publishers are, transient-local only if all are (then their latched samples arrive)."""
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
