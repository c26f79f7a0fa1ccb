//! Procedural houses: floor plans, rooms, doorways and furniture made of named parts.
