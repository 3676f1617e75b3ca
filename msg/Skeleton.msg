# One tracked body from a body-tracking camera, in the camera frame (header.frame_id), metres.
# Joints are parallel arrays: joint_names[i] has positions[3i:3i+3], confidence[i], tracking_state[i].
uint8 TRACKING_NOT_TRACKED=0
uint8 TRACKING_INFERRED=1
uint8 TRACKING_TRACKED=2

std_msgs/Header header
uint32 body_id
string[] joint_names
float32[] positions
float32[] confidence
uint8[] tracking_state
