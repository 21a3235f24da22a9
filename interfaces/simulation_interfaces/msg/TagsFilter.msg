# Filter on tags.
string[] tags

uint8 FILTER_MODE_ANY    = 0            # any tag matches
uint8 FILTER_MODE_ALL    = 1            # every tag must match
uint8 filter_mode
