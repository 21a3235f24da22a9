# A resource given by URI, or inline when uri is empty.
string uri
string resource_string
