# The two wands driven by one visitor's wrists (world frame, header.frame_id).
std_msgs/Header header
uint32 body_id
Wand left
Wand right
