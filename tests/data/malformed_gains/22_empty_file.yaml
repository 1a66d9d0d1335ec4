# expect: a gain file holds a mapping (schema_version, line, controllers); the file is empty
# an empty gain file (a comment only)
