# A region of space; the meaning of points depends on type.
uint8 TYPE_EMPTY         = 0      # no bounds, points is empty
uint8 TYPE_BOX           = 1      # axis-aligned box: points = [min corner, max corner]
uint8 TYPE_CONVEX_HULL   = 2      # convex hull of points (at least 3, not collinear)
uint8 TYPE_SPHERE        = 3      # points[0] = centre, points[1].x = radius

uint8 type
geometry_msgs/Vector3[] points
