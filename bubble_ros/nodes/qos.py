"""Topic names and the QoS chosen for each (see README's topic table)."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SKELETON = "/bubble/skeleton"
SKELETON_TRUTH = "/bubble/skeleton/ground_truth"
WANDS = "/bubble/wands"
FILM_MESH = "/bubble/film/mesh"
FILM_TOPOLOGY = "/bubble/film/topology"
DROPLETS = "/bubble/droplets"
DIAGNOSTICS = "/diagnostics"
SCENE = "/bubble/scene"

# Tracking: sensor-data QoS (best effort, volatile): a lost sample is replaced 33 ms later. Keep 100 (3 s) so
# a burst (a stalled publisher catching up, several bodies per camera frame) is not cut to 5.
SKELETON_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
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
