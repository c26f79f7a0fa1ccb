//! CPU rasterizer: RGB with lighting and procedural textures, z-depth, instance and part labels.
