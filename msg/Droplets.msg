# Aerosol droplets shed by bursting films, world frame: xyz per droplet, radius in metres.
std_msgs/Header header
float32[] positions
float32[] velocities
float32[] radii
