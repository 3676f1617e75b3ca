# One bubble wand in the world frame: the stabilised pose, its velocity, and the hand it came from.
geometry_msgs/Pose pose
geometry_msgs/Vector3 velocity
# Hand position as measured (raw, world frame) and after trajectory smoothing, for drawing both paths.
geometry_msgs/Point raw_position
geometry_msgs/Point smoothed_position
# False while the hand is lost: the pose is held, not measured.
bool tracked
