//! The vocabulary of the simulator's ground truth: part labels, instance ids and one frame's
//! labels. The simulator writes them; only components named *privileged* (the oracle scorer and
//! detector, the runner that routes them) may read a [`FrameTruth`] — the import-rule test says
//! which files. They live here, below the simulator, so that the privileged components need only
//! the task's vocabulary and the zero-shot stack does not depend on the simulator.

use serde::{Deserialize, Serialize};

use crate::task::Category;
use crate::task::named_enum;

named_enum! {
    /// Part label of a primitive. The part image stores `PartKind::id()`; 0 means "nothing".
    /// Names are the words a person (or an attribute prompt) uses for the part.
    PartKind {
        // Structure.
        Wall => "wall",
        Floor => "floor",
        Ceiling => "ceiling",
        Lintel => "lintel",
        Baseboard => "baseboard",
        // Chair (and shared with other furniture where the word is the same).
        Seat => "seat",
        Backrest => "backrest",
        Leg => "leg",
        Armrest => "armrest",
        // Sofa.
        SofaBase => "base",
        SeatCushion => "seat cushion",
        BackCushion => "back cushion",
        // Bed.
        BedFrame => "frame",
        Mattress => "mattress",
        Headboard => "headboard",
        Footboard => "footboard",
        Pillow => "pillow",
        Blanket => "blanket",
        // Toilet.
        Bowl => "bowl",
        ToiletSeat => "toilet seat",
        Lid => "lid",
        Tank => "tank",
        // TV / monitor.
        Screen => "screen",
        Bezel => "bezel",
        Stand => "stand",
        // Plant.
        Pot => "pot",
        Soil => "soil",
        Stem => "stem",
        Leaves => "leaves",
        // Distractors.
        Tabletop => "tabletop",
        Body => "body",
        Door => "door",
        Drawer => "drawer",
        Handle => "handle",
        Basin => "basin",
        Faucet => "faucet",
        Countertop => "countertop",
        Tub => "tub",
        ShelfBoard => "shelf board",
        SidePanel => "side panel",
        LampBase => "lamp base",
        Pole => "pole",
        Shade => "shade",
        Burner => "burner",
        RugSurface => "rug",
        // Added with the multi-storey houses (after the others: part ids are image labels).
        Step => "step",
        Railing => "railing",
    }
}

impl PartKind {
    /// The label stored in part images (1-based; 0 = no surface).
    pub fn id(self) -> u16 {
        PartKind::ALL.iter().position(|p| *p == self).unwrap_or(0) as u16 + 1
    }

    /// The part for a label from a part image, `None` for 0 or an unknown label.
    pub fn from_id(id: u16) -> Option<PartKind> {
        PartKind::ALL.get(usize::from(id).checked_sub(1)?).copied()
    }
}

/// Instance identifier as stored in instance images: 1-based, 0 = no surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct InstanceId(pub u16);

impl InstanceId {
    /// Index into `Scene::instances`.
    pub fn index(self) -> usize {
        usize::from(self.0).saturating_sub(1)
    }
}

/// Ground-truth labels of one observation. Only *privileged* components may read it.
#[derive(Clone, Copy)]
pub struct FrameTruth<'a> {
    /// Instance id per pixel (`InstanceId.0`, 0 = none).
    pub instance_mask: &'a [u16],
    /// Part id per pixel (`PartKind::id`, 0 = none; scene files have no parts).
    pub part_mask: &'a [u16],
    /// Category of each instance id, indexed by id (index 0, no instance, is `None`; so are
    /// objects whose names map to no category).
    pub categories: &'a [Option<Category>],
}
