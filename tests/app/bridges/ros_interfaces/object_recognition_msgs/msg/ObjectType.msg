# The type of a recognized object: the pair (key, db) names it uniquely.

# the object's unique key in the database named by db
string key

# the database's parameters, as a JSON or YAML string (free form: e.g. its type and root URL)
string db
