//! The task's vocabulary, shared by every layer: object categories and Habitat's ObjectNav
//! metrics. It imports nothing of the crate but the message helper `text`, so the simulator, the agent, attributes, config and
//! evaluation can all use it without depending on each other.

pub mod embodiment;
pub mod metrics;
pub mod truth;

/// An enumeration with one stable text name per value, and optionally aliases:
/// `ALL`, `name()`, `Display`, `FromStr` (case-insensitive; `-`, `_` and spaces alike; aliases
/// accepted), serde as the name. The one parser of every named enumeration in the crate (config
/// files, the CLI, sweep axes and the panel all go through it).
///
/// `named_enum! { Doc Name("what it is") { Variant => "name" | "alias", ... } }`; the text in
/// parentheses names the kind in error sentences (default: the type's name).
#[macro_export]
macro_rules! named_enum {
    ($(#[$meta:meta])* $name:ident { $($body:tt)* }) => {
        $crate::named_enum! { $(#[$meta])* $name (stringify!($name)) { $($body)* } }
    };
    ($(#[$meta:meta])* $name:ident ($kind:expr) { $($(#[$vmeta:meta])* $variant:ident => $text:literal $(| $alias:literal)*),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::serde::Serialize, ::serde::Deserialize)]
        #[serde(into = "String", try_from = "String")]
        pub enum $name { $($(#[$vmeta])* $variant),+ }

        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The stable text name used in files, prompts and labels.
            pub fn name(self) -> &'static str {
                match self { $($name::$variant => $text),+ }
            }

            /// The names and aliases `from_str` accepts, for error sentences:
            /// `nearest-frontier (fbe), random, ...`.
            pub fn known_names() -> String {
                let mut known: Vec<String> = Vec::new();
                $(
                    let aliases: &[&str] = &[$($alias),*];
                    known.push(if aliases.is_empty() {
                        $text.to_string()
                    } else {
                        format!("{} ({})", $text, aliases.join(", "))
                    });
                )+
                known.join(", ")
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl From<$name> for String {
            fn from(v: $name) -> String {
                v.name().to_string()
            }
        }

        impl TryFrom<String> for $name {
            type Error = $crate::task::UnknownName;
            fn try_from(s: String) -> Result<Self, $crate::task::UnknownName> {
                s.parse()
            }
        }

        impl ::std::str::FromStr for $name {
            type Err = $crate::task::UnknownName;
            fn from_str(s: &str) -> Result<Self, $crate::task::UnknownName> {
                let wanted = $crate::task::name_key(s);
                $(
                    if $crate::task::name_key($text) == wanted
                        $(|| $crate::task::name_key($alias) == wanted)*
                    {
                        return Ok($name::$variant);
                    }
                )+
                Err($crate::task::UnknownName {
                    kind: $kind,
                    given: $crate::text::one_line(s),
                    known: $name::known_names(),
                })
            }
        }
    };
}
pub use crate::named_enum;

/// How names compare: trimmed, lower case, with `-` and spaces read as `_`.
#[doc(hidden)]
pub fn name_key(s: &str) -> String {
    s.trim().to_ascii_lowercase().replace([' ', '-'], "_")
}

/// A name that matches no value of an enumeration.
#[derive(Debug, Clone, thiserror::Error)]
#[error("unknown {kind} '{given}': use one of {known}")]
pub struct UnknownName {
    #[doc(hidden)]
    pub kind: &'static str,
    #[doc(hidden)]
    pub given: String,
    #[doc(hidden)]
    pub known: String,
}

named_enum! {
    /// Object category of an instance: HM3D's six goal categories, distractors and structure.
    Category("category") {
        Chair => "chair",
        Bed => "bed",
        Plant => "plant",
        Toilet => "toilet",
        TvMonitor => "tv_monitor",
        Sofa => "sofa",
        Table => "table",
        Cabinet => "cabinet",
        Sink => "sink",
        Bathtub => "bathtub",
        Shelf => "shelf",
        Lamp => "lamp",
        Counter => "counter",
        Refrigerator => "refrigerator",
        Stove => "stove",
        Desk => "desk",
        Nightstand => "nightstand",
        Wardrobe => "wardrobe",
        TvStand => "tv_stand",
        Rug => "rug",
        Wall => "wall",
        Floor => "floor",
        Ceiling => "ceiling",
        DoorFrame => "door_frame",
        // Added with the multi-storey houses (after the others, so existing ids keep their place).
        Stairs => "stairs",
        Box => "box",
    }
}

impl Category {
    /// HM3D ObjectNav's goal categories.
    pub const GOALS: [Category; 6] = [
        Category::Chair,
        Category::Bed,
        Category::Plant,
        Category::Toilet,
        Category::TvMonitor,
        Category::Sofa,
    ];

    /// True for the six HM3D goal categories.
    pub fn is_goal(self) -> bool {
        Self::GOALS.contains(&self)
    }

    /// True for walls, floors, ceilings and door frames.
    pub fn is_structure(self) -> bool {
        matches!(
            self,
            Category::Wall | Category::Floor | Category::Ceiling | Category::DoorFrame
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn category_names_round_trip_and_unknown_names_explain_themselves() {
        for c in Category::ALL {
            assert_eq!(c.name().parse::<Category>().unwrap(), *c);
        }
        assert_eq!(
            "TV monitor".parse::<Category>().unwrap(),
            Category::TvMonitor
        );
        let err = "spaceship".parse::<Category>().unwrap_err().to_string();
        assert!(
            err.contains("spaceship") && err.contains("tv_monitor"),
            "{err}"
        );
    }

    #[test]
    fn serde_uses_names() {
        let json = serde_json::to_string(&Category::TvMonitor).unwrap();
        assert_eq!(json, "\"tv_monitor\"");
        let back: Category = serde_json::from_str(&json).unwrap();
        assert_eq!(back, Category::TvMonitor);
    }
}
