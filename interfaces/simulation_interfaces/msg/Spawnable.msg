# Something that can be spawned.
string uri
string description
Bounds spawn_bounds
