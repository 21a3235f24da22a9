# Descriptive information about an entity.
EntityCategory category
string description
string[] tags
