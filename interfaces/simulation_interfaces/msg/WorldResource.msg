# A world that can be loaded.
string name
Resource world_resource
string description
string[] tags
