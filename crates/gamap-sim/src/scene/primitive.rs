//! The simulator's world description: shapes with part labels and materials, grouped into
//! object instances. The house generator writes it; the renderer, the navigability builder and
//! the privileged ground truth read it.

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use gamap_task::task::Category;

/// The labels of the privileged ground truth live with the task's vocabulary, so that the
/// privileged scorer and detector read them without depending on the simulator.
pub use gamap_task::task::truth::{InstanceId, PartKind};

/// Procedural surface pattern; the renderer turns it into texels from surface coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Texture {
    /// Uniform colour with faint noise.
    Plain,
    /// Painted plaster: soft low-frequency mottling.
    Paint,
    /// Wood grain along the primitive's longest local axis.
    Wood,
    /// Woven fabric: fine thread cross-hatch.
    Fabric,
    /// Smooth leather with creases.
    Leather,
    /// Square tiles with grout lines (`scale` = tile size).
    Tiles,
    /// Planks (floors): wood grain in boards of width `scale`.
    Planks,
    /// Carpet / rug: high-frequency speckle.
    Carpet,
    /// Glazed ceramic: smooth with a soft highlight.
    Ceramic,
    /// Brushed metal.
    Metal,
    /// Matte plastic.
    Plastic,
    /// Dark glossy display.
    Screen,
    /// Leaf: veins along the long axis.
    Leaf,
    /// Potting soil.
    Soil,
}

/// What a primitive's surface looks like.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Pattern.
    pub texture: Texture,
    /// Main colour, sRGB in [0, 1].
    pub color: [f32; 3],
    /// Second colour of the pattern (grout, grain, thread), sRGB in [0, 1].
    pub accent: [f32; 3],
    /// Pattern size in metres (tile size, plank width, grain spacing).
    pub scale: f32,
    /// Per-instance seed so no two surfaces share the same noise.
    pub seed: u32,
}

impl Material {
    /// A material with `accent` = a darker `color`, and a 0.1 m pattern scale.
    pub fn new(texture: Texture, color: [f32; 3], seed: u32) -> Self {
        Self {
            texture,
            color,
            accent: [color[0] * 0.7, color[1] * 0.7, color[2] * 0.7],
            scale: 0.1,
            seed,
        }
    }
}

/// Solid shapes, each in its own local frame and centred at the local origin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Box with the given half extents along local x, y, z.
    Box {
        /// Half extents in metres.
        half_extents: Vector3<f64>,
    },
    /// Truncated cone around local z (a cylinder when the radii are equal), spanning
    /// `z ∈ [-half_height, half_height]`; tessellated as a 16-sided prism.
    Cylinder {
        /// Radius at `z = -half_height`.
        radius_bottom: f64,
        /// Radius at `z = +half_height`.
        radius_top: f64,
        /// Half the height.
        half_height: f64,
    },
    /// Ellipsoid with semi-axes along local x, y, z.
    Ellipsoid {
        /// Semi-axes in metres.
        radii: Vector3<f64>,
    },
}

impl Shape {
    /// Half extents of the shape's local bounding box.
    pub fn local_half_extents(&self) -> Vector3<f64> {
        match *self {
            Shape::Box { half_extents } => half_extents,
            Shape::Cylinder {
                radius_bottom,
                radius_top,
                half_height,
            } => {
                let r = radius_bottom.max(radius_top);
                Vector3::new(r, r, half_height)
            }
            Shape::Ellipsoid { radii } => radii,
        }
    }
}

/// One labelled solid of the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Primitive {
    /// Geometry in the local frame.
    pub shape: Shape,
    /// World-from-local transform.
    pub pose: Isometry3<f64>,
    /// Instance this primitive belongs to (an index into `Scene::instances`, plus one).
    pub instance: InstanceId,
    /// Which part of the instance it is.
    pub part: PartKind,
    /// Surface appearance.
    pub material: Material,
}

impl Primitive {
    /// The eight corners of the primitive's local bounding box in world coordinates.
    pub fn world_box_corners(&self) -> [Point3<f64>; 8] {
        let h = self.shape.local_half_extents();
        let mut out = [Point3::origin(); 8];
        for (i, c) in out.iter_mut().enumerate() {
            let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
            let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
            let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
            *c = self.pose * Point3::new(sx * h.x, sy * h.y, sz * h.z);
        }
        out
    }

    /// World-space axis-aligned bounds `(min, max)` of the primitive's bounding box.
    pub fn world_aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let corners = self.world_box_corners();
        let mut lo = corners[0];
        let mut hi = corners[0];
        for c in &corners[1..] {
            lo = lo.inf(c);
            hi = hi.sup(c);
        }
        (lo, hi)
    }
}

/// An object (or a piece of structure) made of primitives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    /// Its id (position in `Scene::instances` plus one).
    pub id: InstanceId,
    /// Its category.
    pub category: Category,
    /// The room it stands in, if any (structure spanning rooms has none).
    pub room: Option<usize>,
    /// Placement on the floor: centre of the footprint and facing direction.
    pub position: Point2<f64>,
    /// Facing direction in radians (the object's front points along `(cos, sin)`).
    pub yaw: f64,
}

/// Everything the renderer and the navigability builder need.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// All solids.
    pub primitives: Vec<Primitive>,
    /// All instances; `instances[i].id == InstanceId(i + 1)`.
    pub instances: Vec<Instance>,
    /// Lower-left corner of the house's floor-plan bounds (world XY).
    pub bounds_min: Point2<f64>,
    /// Upper-right corner of the house's floor-plan bounds (world XY).
    pub bounds_max: Point2<f64>,
    /// Ceiling height in metres.
    pub ceiling_height: f64,
}

impl Scene {
    /// An empty scene with the given bounds.
    pub fn new(bounds_min: Point2<f64>, bounds_max: Point2<f64>, ceiling_height: f64) -> Self {
        Self {
            primitives: Vec::new(),
            instances: Vec::new(),
            bounds_min,
            bounds_max,
            ceiling_height,
        }
    }

    /// Category of each instance id, indexed by id (index 0, no instance, is `None`): the form
    /// ground truth hands to privileged components for any scene.
    pub fn instance_categories(&self) -> Vec<Option<gamap_task::task::Category>> {
        std::iter::once(None)
            .chain(self.instances.iter().map(|i| Some(i.category)))
            .collect()
    }

    /// Adds an instance and returns its id.
    pub fn add_instance(
        &mut self,
        category: Category,
        room: Option<usize>,
        position: Point2<f64>,
        yaw: f64,
    ) -> InstanceId {
        let id = InstanceId(self.instances.len() as u16 + 1);
        self.instances.push(Instance {
            id,
            category,
            room,
            position,
            yaw,
        });
        id
    }

    /// Adds a primitive.
    pub fn add_primitive(
        &mut self,
        instance: InstanceId,
        part: PartKind,
        shape: Shape,
        pose: Isometry3<f64>,
        material: Material,
    ) {
        self.primitives.push(Primitive {
            shape,
            pose,
            instance,
            part,
            material,
        });
    }

    /// The instance with this id.
    pub fn instance(&self, id: InstanceId) -> Option<&Instance> {
        self.instances.get(id.index()).filter(|i| i.id == id)
    }

    /// Ids of all instances of a category.
    pub fn instances_of(&self, category: Category) -> Vec<InstanceId> {
        self.instances
            .iter()
            .filter(|i| i.category == category)
            .map(|i| i.id)
            .collect()
    }

    /// Primitives of one instance.
    pub fn primitives_of(&self, id: InstanceId) -> impl Iterator<Item = &Primitive> {
        self.primitives.iter().filter(move |p| p.instance == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn part_ids_round_trip() {
        for p in PartKind::ALL {
            assert_eq!(PartKind::from_id(p.id()), Some(*p));
        }
        assert_eq!(PartKind::from_id(0), None);
    }
}
