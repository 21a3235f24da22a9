# Ground-truth pose, velocity and acceleration of an entity.
std_msgs/Header header                  # frame of pose and twist; empty frame_id = world
geometry_msgs/Pose pose
geometry_msgs/Twist twist               # observed in header.frame_id
geometry_msgs/Accel acceleration        # same convention as twist
