//! Habitat ObjectNav episode files: read, write, validate.
