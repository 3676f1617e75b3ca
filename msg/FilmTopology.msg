# Triangles of the film mesh; sent (transient-local) only when topology_generation changes.
std_msgs/Header header
uint32 topology_generation
uint32 vertex_count
uint32[] triangles
