# Every film and bubble of the simulation for one frame, world frame, flat arrays.
# Vertex i has positions[3i:3i+3], thickness[i] (metres) and air_flow[i] (strength, N/kg).
# Films are consecutive vertex ranges: film k owns vertices film_offsets[k]..film_offsets[k+1]-1.
# Triangles travel on the topology topic; topology_generation says which triangle set these vertices use.
uint8 FILM_ATTACHED=0
uint8 FILM_BUBBLE=1
uint8 FILM_BURSTING=2

std_msgs/Header header
uint32 topology_generation
float32[] positions
float32[] thickness
float32[] air_flow
uint32[] film_offsets
uint8[] film_states
# Wire frame (rope loop or ring) as a closed polyline, xyz per point.
float32[] wire
# Remaining soap solution in [0, 1] and enclosed volume of each closed bubble (m^3, 0 for films).
float32 solution_level
float32[] film_volumes
