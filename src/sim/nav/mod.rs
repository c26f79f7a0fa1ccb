//! Navigability for a cylindrical agent, geodesic distances and goal view points.
