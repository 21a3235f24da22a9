# Filters of an entity query; an empty field filters nothing.
string filter                   # name filter (POSIX extended regular expression)
EntityCategory[] categories     # any of these categories
TagsFilter tags                 # tag filter
Bounds bounds                   # entities overlapping these bounds
