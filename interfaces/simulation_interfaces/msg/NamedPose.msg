# A predefined pose with a name.
string name
string description
string[] tags
geometry_msgs/Pose pose                 # relative to the world
